// Downloads of the API's files (a run's CSV, Parquet, recording; a sweep's table) that carry this browser's token:
// a link cannot send the Authorization header, so with a token a click on such a link fetches the file with it
// (api.js's download) and hands it to the browser to save. Without a token (solo mode) links work as links.

import { apiUrl, download, token } from './api.js';
import { listen } from './dom.js';

/**
 * Every click in `root` on an `a[download]` to the API goes through `download` while a token is held. `say(text)`
 * tells the user what happens (the file asked for, then saved); `onError(err)` when it could not be saved.
 * Returns what removes the listener.
 */
export function carryToken(root, { say = () => {}, onError }) {
  return listen(root, 'click', (event) => {
    const a = event.target instanceof Element ? event.target.closest('a[download]') : null;
    if (!a || !token() || !a.href.startsWith(apiUrl('').href)) return;
    event.preventDefault();
    const file = a.getAttribute('download') || 'download';
    say(`Downloading ${file}…`);
    download(a.href, file).then(() => say(`${file} downloaded.`), onError);
  });
}
