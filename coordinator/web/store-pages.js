// The store map (each store's aisles from its layout, where each robot
// is, which aisles are busy and which hold shelves to restock, live from
// the event stream) and the admin page (scans, bundle import, tokens,
// the audit log). Uses app.js's api, esc, model, page.

import { $, api, boundedCache, esc, model } from './core.js';

// ------------------------------------------------------------ store map
// A store's layout, read again after a minute (an admin may change it).
export const layoutCache = boundedCache(50);
export let mapStore = '';

export async function renderMap() {
  const stores = await api('GET', '/api/stores');
  const sel = $('map-store');
  if (sel.options.length !== stores.length) {
    sel.innerHTML = stores.map(s => `<option value="${esc(s.store)}">${esc(s.store)} (${s.aisles} aisles, ${s.boards} boards)</option>`).join('');
  }
  mapStore = sel.value || (stores[0] && stores[0].store) || '';
  if (!mapStore) { $('map').innerHTML = '<p>No store has a layout yet (coordinator layout import FILE).</p>'; return; }
  sel.value = mapStore;
  const minute = Math.floor(Date.now() / 60000);
  const layout = await layoutCache.get(`${mapStore}@${minute}`, () => api('GET', `/api/stores/${encodeURIComponent(mapStore)}/layout`));
  const q = encodeURIComponent(mapStore);
  const [shelves, running] = await Promise.all([
    api('GET', `/api/shelves?store=${q}&order=urgency&limit=500`),
    api('GET', `/api/jobs?store=${q}&state=running&limit=500`),
  ]);
  const toRestock = new Map();
  shelves.shelves.forEach((s, i) => { if (shelves.attention[i] && shelves.attention[i].urgency === 'restock') toRestock.set(s.id.aisle, (toRestock.get(s.id.aisle) || 0) + 1); });
  const busy = new Set(running.jobs.map(j => j.job.shelf.aisle));
  const robots = [...model.robots.values()].filter(r => r.store === mapStore).sort((a, b) => a.robot.localeCompare(b.robot));
  const aisles = [...layout.aisles].sort((a, b) => a.aisle - b.aisle);
  const W = 70, GAP = 24, TOP = 30, BAY = 26;
  const maxBays = Math.max(1, ...aisles.map(a => a.bays.length));
  const height = TOP + maxBays * BAY + 70;
  const x = i => 20 + i * (W + GAP);
  const svg = [`<svg viewBox="0 0 ${x(aisles.length) + 20} ${height}" width="${x(aisles.length) + 20}" height="${height}" role="img" aria-label="map of ${esc(mapStore)}">`];
  aisles.forEach((a, i) => {
    const cls = busy.has(a.aisle) ? 'aisle busy' : 'aisle';
    svg.push(`<g class="${cls}" data-aisle="${a.aisle}"><text x="${x(i) + W / 2}" y="18" text-anchor="middle">aisle ${a.aisle}</text>`);
    a.bays.forEach((b, j) => svg.push(`<rect class="bay" x="${x(i)}" y="${TOP + j * BAY}" width="${W}" height="${BAY - 4}"><title>aisle ${a.aisle} bay ${b.bay}: ${b.boards.length} boards</title></rect>`));
    const n = toRestock.get(a.aisle);
    if (n) svg.push(`<text class="restock" x="${x(i) + W / 2}" y="${TOP + a.bays.length * BAY + 14}" text-anchor="middle">${n} to restock</text>`);
    svg.push('</g>');
  });
  robots.forEach((r, k) => {
    const i = aisles.findIndex(a => a.aisle === r.aisle);
    if (i < 0) return;
    const cx = x(i) + W / 2, cy = height - 28 + (k % 2) * 12 - 6;
    svg.push(`<g class="robot ${r.status.toLowerCase()}" data-robot="${esc(r.robot)}"><circle cx="${cx - 20 + (k % 3) * 20}" cy="${cy}" r="7"><title>${esc(r.robot)}: ${esc(r.status.toLowerCase())}${r.current_job ? `, job ${esc(r.current_job[0])}` : ''}</title></circle></g>`);
  });
  svg.push('</svg>');
  const legend = `<p class="muted">${robots.length} robot(s) here · ${busy.size} aisle(s) with a job running (blue) · ${[...toRestock.values()].reduce((a, b) => a + b, 0)} shelf(s) to restock ·
    ${robots.map(r => `<span class="badge ${r.status.toLowerCase()}">${esc(r.robot)} aisle ${r.aisle}</span>`).join(' ')}</p>`;
  $('map').innerHTML = legend + svg.join('');
}
$('map-store').onchange = () => renderMap();

// ------------------------------------------------------------ admin
export async function renderAdmin() {
  const stores = await api('GET', '/api/stores');
  const sel = $('scan-store'), keep = sel.value;
  sel.innerHTML = stores.map(s => `<option value="${esc(s.store)}">${esc(s.store)}</option>`).join('');
  if (keep) sel.value = keep;
  if (!document.body.classList.contains('may-administer')) {
    $('audit-log').innerHTML = '<p class="muted">The audit log and tokens need the admin role.</p>';
    return;
  }
  const [tokens, audit] = await Promise.all([api('GET', '/api/tokens'), api('GET', '/api/audit?limit=50')]);
  $('token-list').innerHTML = tokens.map(t => `<tr data-token="${esc(t.name)}"><td>${esc(t.name)}</td><td>${esc(t.role)}</td><td>${esc(new Date(t.issued_ms).toLocaleString())}</td>
    <td><button data-revoke="${esc(t.name)}">revoke</button></td></tr>`).join('');
  $('audit-log').innerHTML = `<table><thead><tr><th>#</th><th>When</th><th>Who</th><th>What</th><th>Outcome</th></tr></thead><tbody>${audit.entries.map(e =>
    `<tr><td class="num">${e.seq}</td><td>${esc(new Date(e.at_ms).toLocaleString())}</td><td>${esc(e.who)}</td><td>${esc(e.action)}</td><td>${esc(e.outcome)}</td></tr>`).join('')}</tbody></table>
    <p class="muted">${audit.entries.length} of ${audit.total} entries, newest first</p>`;
}

export const adminMsg = (id, ok, text) => { const m = $(id); m.className = `msg ${ok ? 'ok' : 'err'}`; m.textContent = text; };

$('scan-form').addEventListener('submit', async ev => {
  ev.preventDefault();
  try {
    const r = await api('POST', '/api/scans', { store: $('scan-store').value });
    adminMsg('scan-msg', true, `queued ${r.jobs.length} audit(s)`);
  } catch (e) { adminMsg('scan-msg', false, e.message); }
});

$('import-form').addEventListener('submit', async ev => {
  ev.preventDefault();
  const file = $('import-file').files[0];
  if (!file) return;
  try {
    const bundle = JSON.parse(await file.text());
    const r = await api('POST', '/api/programs/import', bundle);
    adminMsg('import-msg', true, `stored ${r.stored} program version(s), ${r.unchanged} unchanged`);
    model.programsDirty = true;
  } catch (e) { adminMsg('import-msg', false, e.message); }
});

$('token-form').addEventListener('submit', async ev => {
  ev.preventDefault();
  try {
    const r = await api('POST', '/api/tokens', { name: $('token-name').value, role: $('token-role').value });
    adminMsg('token-msg', true, `token ${r.info.name} (${r.info.role}), shown once: ${r.token}`);
    renderAdmin();
  } catch (e) { adminMsg('token-msg', false, e.message); }
});

$('token-list').addEventListener('click', async ev => {
  const name = ev.target.dataset.revoke;
  if (!name || !confirm(`Revoke token ${name}? Requests with it are refused from now on.`)) return;
  try { await api('DELETE', `/api/tokens/${encodeURIComponent(name)}`); adminMsg('token-msg', true, `revoked ${name}`); renderAdmin(); }
  catch (e) { adminMsg('token-msg', false, e.message); }
});
