// What every page of the dashboard shares: the element lookup, escaping,
// the JSON API call (with the session's token), the live model the event
// stream keeps, which page is shown, and the render it schedules. Imports
// nothing but the session, so every module can import it first.

import { authFetch } from './session.js';

export const $ = id => document.getElementById(id);
// What the Content-Security-Policy blocked, if anything (the browser test
// checks it stays empty).
export const cspViolations = [];
document.addEventListener('securitypolicyviolation', e => cspViolations.push(`${e.violatedDirective}: ${e.blockedURI || 'inline'}`));
export const esc = s => String(s ?? '').replace(/[&<>"']/g, c => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[c]));
export const stateName = s => (typeof s === 'string' ? s : Object.keys(s)[0]).toLowerCase();
export const stateRobot = s => (typeof s === 'string' ? '' : (Object.values(s)[0].robot || ''));
export const stateReason = s => (typeof s === 'string' ? '' : (Object.values(s)[0].reason || ''));
export const rowsText = r => typeof r === 'string' ? 'rows filling the depth' : `${r.Count} row${r.Count === 1 ? '' : 's'}`;
export const count = (n, word) => `<b>${n}</b> ${word}${n === 1 ? '' : 's'}`;

export async function api(method, path, body) {
  const init = { method, headers: {} };
  if (body !== undefined) { init.headers['content-type'] = 'application/json'; init.body = JSON.stringify(body); }
  const res = await authFetch(path, init);
  const text = await res.text();
  const data = text ? JSON.parse(text) : null;
  if (!res.ok) {
    // The answer stays on the error: a refused confirmation (422) carries
    // the teaching session and the slots the robot cannot reach.
    const err = new Error(data && (data.error || data.refused) ? (data.error || data.refused) : `${res.status} ${res.statusText}`);
    err.status = res.status; err.data = data;
    throw err;
  }
  return data;
}

export const stateText = s => {
  if (typeof s === 'string') return s.toLowerCase();
  const [name, v] = Object.entries(s)[0];
  switch (name) {
    case 'Assigned': return `assigned to ${v.robot} (attempt ${v.attempt})`;
    case 'Running': return `running on ${v.robot} (attempt ${v.attempt})`;
    case 'Completed': return `completed by ${v.robot} (attempt ${v.attempt})`;
    case 'Failed': return `failed (attempt ${v.attempt}): ${v.reason}`;
    case 'Cancelled': return `cancelled: ${v.reason}`;
    default: return name.toLowerCase();
  }
};
export const quantityText = q => q === 'Fill' ? 'fill' : q === 'Audit' ? 'audit' : `${q.Items} item${q.Items === 1 ? '' : 's'}`;
export const dateTime = ms => ms ? new Date(ms).toLocaleString() : '';

// ------------------------------------------------------------ live model
export const model = { robots: new Map(), jobsDirty: true, programsDirty: true, shelvesDirty: true };
// The page shown (set by app.js's router).
export const nav = { page: 'fleet' };
let renderQueued = false;

// The router's render, set once by app.js (core imports no page).
let renderer = () => {};
export function setRenderer(render) { renderer = render; }

// Coalesces the live feed's changes into one render every 200 ms.
export function scheduleRender() {
  if (renderQueued) return;
  renderQueued = true;
  setTimeout(() => { renderQueued = false; renderer(); }, 200);
}

// A cache of promises, bounded to `max` entries (the oldest go first); a
// load that fails is forgotten, so the next use tries again.
export function boundedCache(max) {
  const entries = new Map();
  return {
    get(key, load) {
      if (entries.has(key)) return entries.get(key);
      const promise = load();
      entries.set(key, promise);
      promise.catch(() => { if (entries.get(key) === promise) entries.delete(key); });
      while (entries.size > max) entries.delete(entries.keys().next().value);
      return promise;
    },
    clear() { entries.clear(); },
    delete(key) { entries.delete(key); },
  };
}
