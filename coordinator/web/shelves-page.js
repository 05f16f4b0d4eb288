// The shelves page: shelf records in "needs attention" order with their
// urgency, filters and a summary per store; each shelf's picture drawn
// from its record (which slots are filled, out of view or off their
// slot); and a shelf's detail: its fill over time, what told it, and the
// jobs and audits that ran there. Uses app.js's api, esc, model, page.

import { $, api, boundedCache, dateTime, esc, model, nav, quantityText, stateName } from './core.js';
import { PICTURE_LEGEND, layoutOf, pictures } from './pictures.js';
import { lineChart } from './charts.js';
import { openJob, scheduleFill } from './follow-up.js';

// ------------------------------------------------------------ shelf list
export const SHELVES_PER_PAGE = 24;
export let shelfPage = 0;
// Program versions never change; the newest 200 are kept.
export const programCache = boundedCache(200);
export function programAt(ref) {
  return programCache.get(`${ref.id}@${ref.version}`, () => api('GET', `/api/programs/${encodeURIComponent(ref.id)}?version=${ref.version}`));
}

export async function renderShelves() {
  if (!model.shelvesDirty) return;
  model.shelvesDirty = false;
  // One page of shelf records, kept by the coordinator (never rebuilt
  // here from the job history).
  const q = new URLSearchParams({ order: $('shelf-order').value, offset: shelfPage * SHELVES_PER_PAGE, limit: SHELVES_PER_PAGE });
  if ($('shelf-store').value) q.set('store', $('shelf-store').value);
  if ($('shelf-aisle').value) q.set('aisle', $('shelf-aisle').value);
  if ($('shelf-low').checked) q.set('below', '0.7');
  const [p, stores] = await Promise.all([api('GET', `/api/shelves?${q}`), api('GET', '/api/stores')]);
  // A summary per store: how many shelves need what.
  $('shelf-summary').innerHTML = stores.map(s => `<span data-store-summary="${esc(s.store)}"><b>${esc(s.store)}</b>: ${s.shelves.restock} to restock, ${s.shelves.restocking} restocking, ${s.shelves.check} to check, ${s.shelves.ok} ok</span>`).join(' · ');
  const storeSel = $('shelf-store');
  if (storeSel.options.length - 1 !== stores.length) {
    const keep = storeSel.value;
    storeSel.innerHTML = '<option value="">all stores</option>' + stores.map(s => `<option value="${esc(s.store)}">${esc(s.store)}</option>`).join('');
    storeSel.value = keep;
  }
  const pages = Math.max(1, Math.ceil(p.total / SHELVES_PER_PAGE));
  if (shelfPage > pages - 1) { shelfPage = pages - 1; model.shelvesDirty = true; return renderShelves(); }
  $('shelf-page').textContent = `${p.total} shelves · page ${shelfPage + 1}/${pages}`;
  const html = await Promise.all(p.shelves.map(async (s, i) => {
    const key = `${s.id.store}/${s.id.aisle}/${s.id.bay}/${s.id.board}`;
    // The coordinator's urgency: fill against the store's threshold, an
    // open job, the last audit's findings.
    const att = p.attention[i] || { urgency: 'ok', reason: '' };
    try {
      const program = await programAt(s.program);
      const pic = await layoutOf(program.goal, program.product, s.geometry);
      const filled = Math.min(pic.slots.length, s.filled.length);
      const by = s.seen_by && (s.seen_by.Job || s.seen_by.Audit);
      const seen = by ? ` · seen by ${esc(by.robot)}${s.seen_by.Audit ? ' (audit)' : ''}` : '';
      const untidy = [
        s.hidden && s.hidden.length ? `${s.hidden.length} out of view` : '',
        s.off_slot && s.off_slot.length ? `${s.off_slot.length} off their slot` : '',
        s.label_turned && s.label_turned.length ? `${s.label_turned.length} label turned` : '',
        s.foreign ? `${s.foreign} foreign` : '',
      ].filter(Boolean).join(', ');
      return `<div class="card ${att.urgency}" data-shelf="${esc(key)}" data-filled="${filled}" data-urgency="${att.urgency}">
        <div class="name"><span>${esc(key)}</span><span class="badge ${att.urgency}" title="${esc(att.reason)}">${esc(att.urgency)}</span></div>
        <div class="meta urgency">${esc(att.reason)}</div>
        <div class="meta">${esc(s.product)} · ${esc(pic.label)} · ${filled}/${s.slots} slots filled (${Math.round(100 * s.fill_ratio)}%)${seen}${untidy ? ` · <span class="untidy">${esc(untidy)}</span>` : ''}</div>
        ${pictures(s.geometry, program.product, pic, s, 300)}
        <div class="card-actions"><button type="button" data-open-shelf="${esc(key)}">history and jobs</button></div></div>`;
    } catch (e) { return `<div class="card fault"><div class="name">${esc(key)}</div><div class="msg err">${esc(e.message)}</div></div>`; }
  }));
  $('shelves').innerHTML = html.join('') || '<p>No shelf has been restocked yet.</p>';
}
for (const id of ['shelf-order', 'shelf-store', 'shelf-low', 'shelf-aisle']) $(id).onchange = () => { shelfPage = 0; model.shelvesDirty = true; renderShelves(); };
$('shelf-prev').onclick = () => { shelfPage = Math.max(0, shelfPage - 1); model.shelvesDirty = true; renderShelves(); };
$('shelf-next').onclick = () => { shelfPage += 1; model.shelvesDirty = true; renderShelves(); };

$('shelves').addEventListener('click', ev => {
  const key = ev.target.dataset.openShelf;
  if (key) openShelf(key);
});

// ------------------------------------------------------------ shelf detail
export let openShelfKey = null;

export async function openShelf(key) {
  openShelfKey = key;
  if (nav.page !== 'shelves') location.hash = '#shelves';
  await renderShelfDetail();
  $('shelf-detail').scrollIntoView({ block: 'nearest' });
}

export const seenByText = by => !by ? 'recorded, nothing seen yet'
  : by.Audit ? `a look by ${by.Audit.robot} (${by.Audit.job})` : `${by.Job.job} on ${by.Job.robot}`;

export async function renderShelfDetail() {
  const box = $('shelf-detail');
  if (!openShelfKey) { box.classList.add('hidden'); return; }
  const [store, aisle, bay, board] = openShelfKey.split('/');
  const at = new URLSearchParams({ store, aisle, bay, board });
  let listed, history, jobs;
  try {
    [listed, history, jobs] = await Promise.all([
      api('GET', `/api/shelves?${at}&limit=1`),
      api('GET', `/api/shelves/${encodeURIComponent(store)}/${aisle}/${bay}/${board}/history`),
      api('GET', `/api/jobs?${at}&limit=10`),
    ]);
  } catch (e) { box.innerHTML = `<div class="msg err">${esc(e.message)}</div>`; box.classList.remove('hidden'); return; }
  const s = listed.shelves[0], att = listed.attention[0] || { urgency: 'ok', reason: '' };
  if (!s) { box.innerHTML = `<div class="msg err">no shelf ${esc(openShelfKey)}</div>`; return; }
  const program = await programAt(s.program);
  const pic = await layoutOf(program.goal, program.product, s.geometry);
  const points = history.points;
  const chart = points.length
    ? lineChart({ xs: points.map(p => p.at_ms), series: [{ name: '', values: points.map(p => (p.slots ? Math.round(1000 * p.filled / p.slots) / 10 : 0)) }], yMax: 100, unit: ' %', step: true, width: 520, label: 'fill over time' })
    : '<p class="muted">Nothing learned about this shelf yet.</p>';
  box.innerHTML = `<div class="toolbar"><h3>${esc(openShelfKey)}</h3><span class="badge ${att.urgency}">${esc(att.urgency)}</span>
      <span class="muted">${esc(s.product)} · ${esc(s.program.id)} v${s.program.version} · ${s.filled.length} of ${s.slots} slots filled · ${esc(att.reason)}</span>
      <span class="grow"></span>
      <button type="button" class="needs-operator" id="shelf-fill"${s.active_job ? ' disabled title="a job is restocking it"' : ''}>schedule a fill</button>
      <button type="button" class="needs-operator" id="shelf-audit">look now (audit)</button>
      <button type="button" id="shelf-detail-close">close</button><span class="msg" id="shelf-msg"></span></div>
    <div class="shelf-detail-body">
      <div><div class="view-label">from the front (every row behind counted)</div>${pictures(s.geometry, program.product, pic, s, 420)}${PICTURE_LEGEND}</div>
      <div><div class="view-label">fill over time</div><div id="shelf-chart">${chart}</div>
        <table class="compact"><thead><tr><th>When</th><th>Filled</th><th>Told by</th></tr></thead>
        <tbody id="shelf-history">${points.slice().reverse().map(p => `<tr><td>${esc(dateTime(p.at_ms))}</td><td>${p.filled}/${p.slots}</td><td>${esc(seenByText(p.seen_by))}</td></tr>`).join('')}</tbody></table>
        <h4>Jobs and audits here</h4>
        <table class="compact"><thead><tr><th>Job</th><th>Kind</th><th>State</th><th>Placed</th><th>Created</th></tr></thead>
        <tbody id="shelf-jobs">${jobs.jobs.map(j => `<tr data-job="${esc(j.job.id)}"><td><a href="#jobs" data-open-job="${esc(j.job.id)}">${esc(j.job.id)}</a></td>
          <td>${esc(quantityText(j.job.quantity))}</td><td><span class="badge ${stateName(j.state)}">${esc(stateName(j.state))}</span></td>
          <td>${j.job.quantity === 'Audit' ? '–' : j.progress.placed}</td><td>${esc(dateTime(j.job.created_ms))}</td></tr>`).join('') || '<tr><td colspan="5">none</td></tr>'}</tbody></table>
        ${jobs.total > jobs.jobs.length ? `<p class="muted">the newest ${jobs.jobs.length} of ${jobs.total}</p>` : ''}
      </div></div>`;
  box.classList.remove('hidden');
  $('shelf-detail-close').onclick = () => { openShelfKey = null; box.classList.add('hidden'); };
  $('shelf-fill').onclick = async () => {
    try { const job = await scheduleFill(s); $('shelf-msg').className = 'msg ok'; $('shelf-msg').textContent = `queued ${job}`; $('shelf-msg').dataset.job = job; }
    catch (e) { $('shelf-msg').className = 'msg err'; $('shelf-msg').textContent = e.message; }
  };
  $('shelf-audit').onclick = async () => {
    try { const r = await api('POST', '/api/scans', { store, aisle: +aisle, bay: +bay, board: +board }); $('shelf-msg').className = 'msg ok'; $('shelf-msg').textContent = `queued ${r.jobs.join(', ')}`; }
    catch (e) { $('shelf-msg').className = 'msg err'; $('shelf-msg').textContent = e.message; }
  };
}
$('shelf-detail').addEventListener('click', ev => {
  const job = ev.target.dataset.openJob;
  if (job) { ev.preventDefault(); openJob(job); }
});
