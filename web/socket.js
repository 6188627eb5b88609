// The stream of one run (WS /api/runs/{id}/stream): decoded frames to `onFrame`, and a connection that comes back
// by itself. A reconnect asks for the history again, so the charts are whole after it.

import { STREAM } from './events.js';
import { decodeChunk } from './frames.js';

/** ws:// or wss:// URL of a run's stream, from the page's location. */
export function streamUrl(base, runId, params = {}) {
  const url = new URL(`api/runs/${runId}/stream`, base);
  url.protocol = url.protocol === 'https:' ? 'wss:' : 'ws:';
  for (const [key, value] of Object.entries(params)) {
    if (value !== undefined && value !== null && value !== '') url.searchParams.set(key, String(value));
  }
  return url.href;
}

function withFormat(url) {
  const u = new URL(url);
  if (!u.searchParams.has('format')) u.searchParams.set('format', 'binary');
  return u.href;
}

export class RunStream {
  /**
   * `url`: the stream's URL, or an async function giving a fresh one for each connection (a one-time ticket in
   * it: the token itself never goes in a URL; an error it throws with a `status` refuses the stream, another is
   * a dropped connection). `onFrame(frame)` for every decoded frame; `onState(state, detail)` with 'open',
   * 'reconnecting' (detail: the seconds until the next try), 'closed' (the run ended) or 'refused' (detail: the
   * reason).
   */
  constructor(url, { onFrame, onState = () => {}, binary = true }) {
    // binary chunk frames (float32 signals): about a third of JSON's bytes, and no number printing on the server
    this.url = url;
    this.binary = binary;
    this.onFrame = onFrame;
    this.onState = onState;
    this.tries = 0;
    this.closed = false;
    this.ended = false;
    this.ws = null;
    this.timer = null;
  }

  open() {
    this.closed = false;
    if (typeof this.url !== 'function') {
      this.connect(this.url);
      return;
    }
    const asked = this.url();
    this.asked = asked;
    asked.then((url) => {
      if (!this.closed && this.asked === asked) this.connect(url);
    }, (err) => {
      if (this.closed || this.asked !== asked) return;
      if (err?.status) this.onState(STREAM.refused, err.detail ?? err.message);
      else this.retry();
    });
  }

  retry() {
    const delay = Math.min(5, 0.5 * 2 ** this.tries++);
    this.onState(STREAM.reconnecting, delay);
    this.timer = setTimeout(() => { this.timer = null; this.open(); }, delay * 1000);
  }

  /** The server answers again: a stream waiting to reconnect tries now, its back-off started over. */
  reconnectNow() {
    if (this.closed || this.ended || this.timer === null) return;
    clearTimeout(this.timer);
    this.timer = null;
    this.tries = 0;
    this.open();
  }

  connect(url) {
    const ws = new WebSocket(this.binary ? withFormat(url) : url);
    ws.binaryType = 'arraybuffer';
    this.ws = ws;
    ws.onopen = () => {
      this.tries = 0;
      this.onState(STREAM.open);
    };
    let hello = null; // a reduced chunk's lanes and signals are its stream's hello's
    ws.onmessage = (msg) => {
      if (this.ws !== ws) return; // closed by the page: what was still on its way is not this stream's
      let frame;
      try { frame = typeof msg.data === 'string' ? JSON.parse(msg.data) : decodeChunk(msg.data, hello); } catch { return; }
      if (frame.type === 'hello') hello = frame;
      if (frame.type === 'end') this.ended = true;
      this.onFrame(frame);
    };
    ws.onclose = (ev) => {
      if (this.ws !== ws) return;
      this.ws = null;
      if (this.closed || this.ended) {
        this.onState(STREAM.closed);
      } else if (ev.code === 1008) {
        this.onState(STREAM.refused, ev.reason || 'the server refused the stream');
      } else {
        this.retry();
      }
    };
  }

  /** Connect again now, with a fresh URL (the charts' width or window changed): the history comes anew. */
  reopen() {
    if (this.closed || this.ended) return;
    const ws = this.ws;
    this.ws = null;
    clearTimeout(this.timer);
    if (ws) ws.close(1000);
    this.open();
  }

  close() {
    this.closed = true;
    this.asked = null;
    clearTimeout(this.timer);
    this.timer = null;
    if (this.ws) this.ws.close(1000);
    this.ws = null;
  }
}
