// The one way the dashboard builds elements, HTML and SVG: text is always set as text and attributes as attribute
// values, so data from the server is never parsed as markup. No module parses markup (innerHTML, outerHTML,
// insertAdjacentHTML): web/tests/dom.test.js fails when one does.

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

/**
 * An SVG element (in the SVG namespace), attributes as for `el` (`className` is the class attribute); `content`
 * its text content (a string or a number) or its children (SVG nodes, or strings that become text).
 */
export function svg(tag, attrs = {}, content = null) {
  const node = document.createElementNS(SVG_NS, tag);
  if (typeof content === 'string' || typeof content === 'number') return fill(node, { ...attrs, text: String(content) }, [], false);
  return fill(node, attrs, content ?? [], false);
}

/** The element of an id in the page. */
export const byId = (id) => document.getElementById(id);

/** Set a node's text only when it changed (a live region then speaks only of changes). */
export function setText(node, text) {
  if (node.textContent !== text) node.textContent = text;
}

/** `node.addEventListener(type, fn)`; returns what removes it again. */
export function listen(node, type, fn, options = undefined) {
  node.addEventListener(type, fn, options);
  return () => node.removeEventListener(type, fn, options);
}
