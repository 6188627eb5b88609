// Swagger UI of the API at /docs, from npm's swagger-ui-dist served under /vendor/swagger-ui: a file of its own,
// not an inline script, so the page keeps the server's Content-Security-Policy (script-src 'self').
/* global SwaggerUIBundle */
window.ui = SwaggerUIBundle({
  url: '/openapi.json',
  dom_id: '#swagger-ui',
  layout: 'BaseLayout',
  deepLinking: true,
  showExtensions: true,
  showCommonExtensions: true,
  presets: [SwaggerUIBundle.presets.apis, SwaggerUIBundle.SwaggerUIStandalonePreset],
});
