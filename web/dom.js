// The one way the dashboard builds elements: text is always set as text, so data from the server is never parsed
// as markup. No innerHTML with data anywhere; `escapeHtml` is for the few templates of static markup.

const SVG_NS = 'http://www.w3.org/2000/svg';

function fill(node, attrs, children, property) {
  for (const [key, value] of Object.entries(attrs)) {
    if (value === undefined || value === null || value === false) continue;
    if (key === 'text') node.textContent = value;
    else if (key === 'className' && property) node.className = value;
    else if (key === 'className') node.setAttribute('class', value);
    // through the CSSOM: a style attribute is inline markup, which the server's Content-Security-Policy refuses
    else if (key === 'style') node.style.cssText = value;
    else node.setAttribute(key, value === true ? '' : String(value));
  }
  for (const child of [children].flat()) if (child) node.append(child);
  return node;
}

/**
 * An HTML element: `attrs` are attributes (`className` the class, `text` its text content, `style` its declarations
 * set through the CSSOM; null, undefined and false are left out, true is an empty attribute); `children` nodes or
 * strings (strings become text).
 */
export function el(tag, attrs = {}, children = []) {
  return fill(document.createElement(tag), attrs, children, true);
}

/** An SVG element, attributes as for `el`; `text` its text content. */
export function svg(tag, attrs = {}, text = null) {
  return fill(document.createElementNS(SVG_NS, tag), text === null ? attrs : { ...attrs, text }, [], false);
}

/** The element of an id in the page. */
export const byId = (id) => document.getElementById(id);

/** `text` with the five characters HTML gives a meaning escaped. */
export function escapeHtml(text) {
  return String(text ?? '').replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' })[c]);
}

/** Set a node's text only when it changed (a live region then speaks only of changes). */
export function setText(node, text) {
  if (node.textContent !== text) node.textContent = text;
}

/** `node.addEventListener(type, fn)`; returns what removes it again. */
export function listen(node, type, fn, options = undefined) {
  node.addEventListener(type, fn, options);
  return () => node.removeEventListener(type, fn, options);
}
