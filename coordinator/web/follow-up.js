// Follow-up for a store manager: the alert area every page shows (what
// needs someone now, each alert cleared when it is resolved) and a job's
// detail with the timeline of its history. Uses app.js's api, esc, model.

import { $, api, dateTime, esc, model, nav, quantityText, stateName, stateText } from './core.js';
import { openShelf } from './shelves-page.js';

// ------------------------------------------------------------ alerts
export const FAILED_ALERT_MS = 3600 * 1000;
export let alertsLoading = false, alertsAt = 0;

// Robots at fault or offline (from the live model), jobs failed in the
// last hour and not retried since, shelves below their store's threshold
// with no job open. Fetched at most every few seconds.
export async function renderAlerts(force) {
  if (alertsLoading || (!force && Date.now() - alertsAt < 3000)) return;
  alertsLoading = true;
  try {
    const alerts = [];
    for (const r of [...model.robots.values()].sort((a, b) => a.robot.localeCompare(b.robot))) {
      if (r.status === 'Fault') alerts.push({ kind: 'robot', level: 'fault', text: `${r.robot} (${r.store}) reports a fault` });
      else if (r.status === 'Offline') alerts.push({ kind: 'robot', level: 'offline', text: `${r.robot} (${r.store}) is offline` });
    }
    const [failed, shelves] = await Promise.all([api('GET', '/api/jobs?state=failed&limit=20'), api('GET', '/api/shelves?order=urgency&limit=20')]);
    const now = Date.now();
    for (const j of failed.jobs) {
      const at = j.history.length ? j.history[j.history.length - 1].at_ms : j.job.created_ms;
      if (now - at > FAILED_ALERT_MS) continue;
      alerts.push({ kind: 'job', level: 'failed', job: j.job.id, text: `${j.job.id} at ${j.job.store} ${j.job.shelf.aisle}/${j.job.shelf.bay}/${j.job.shelf.board} ${stateText(j.state)}` });
    }
    shelves.shelves.forEach((s, i) => {
      const a = shelves.attention[i];
      if (!a || a.urgency !== 'restock') return;
      const key = `${s.id.store}/${s.id.aisle}/${s.id.bay}/${s.id.board}`;
      alerts.push({ kind: 'shelf', level: 'restock', shelf: s, key, text: `${key} (${s.product}): ${a.reason}` });
    });
    $('alerts').innerHTML = alerts.map((a, i) => `<div class="alert ${a.level}" data-alert="${a.kind}" data-index="${i}">
      <span class="badge ${a.level}">${esc(a.level)}</span> ${esc(a.text)}
      ${a.kind === 'job' ? `<button class="needs-operator" data-alert-retry="${esc(a.job)}">retry</button> <a href="#jobs" data-open-job="${esc(a.job)}">details</a>` : ''}
      ${a.kind === 'shelf' ? `<button class="needs-operator" data-alert-fill="${i}">schedule a fill</button> <a href="#shelves" data-open-shelf="${esc(a.key)}">history</a>` : ''}</div>`).join('');
    $('alerts').classList.toggle('hidden', alerts.length === 0);
    $('alerts').dataset.count = alerts.length;
    renderAlerts.current = alerts;
  } catch (e) {
    $('alerts').innerHTML = `<div class="alert failed">alerts unavailable: ${esc(e.message)}</div>`;
    $('alerts').classList.remove('hidden');
  } finally {
    alertsAt = Date.now();
    alertsLoading = false;
  }
}

// A fill job for a shelf record's location, with the program version it
// holds; resolves to the new job's id.
export async function scheduleFill(s) {
  const spec = {
    store: s.id.store, shelf: { aisle: s.id.aisle, bay: s.id.bay, board: s.id.board, geometry: s.geometry },
    program: s.program.id, program_version: s.program.version, quantity: 'Fill', priority: 5, not_before_ms: null, deadline_ms: null,
  };
  model.jobsDirty = model.shelvesDirty = true;
  return (await api('POST', '/api/jobs', spec)).job;
}

$('alerts').addEventListener('click', async ev => {
  const t = ev.target;
  if (t.dataset.openJob) { openJob(t.dataset.openJob); return; }
  if (t.dataset.openShelf) { ev.preventDefault(); openShelf(t.dataset.openShelf); return; }
  const retry = t.dataset.alertRetry, fill = t.dataset.alertFill;
  if (!retry && fill === undefined) return;
  t.disabled = true;
  try {
    if (retry) {
      const r = await api('POST', `/api/jobs/${encodeURIComponent(retry)}/retry`);
      t.replaceWith(Object.assign(document.createElement('span'), { className: 'msg ok', textContent: `queued ${r.job}` }));
    } else {
      const job = await scheduleFill(renderAlerts.current[+fill].shelf);
      t.replaceWith(Object.assign(document.createElement('span'), { className: 'msg ok', textContent: `queued ${job}`, id: 'alert-fill-job' }));
      $('alert-fill-job').dataset.job = job;
    }
    model.jobsDirty = model.shelvesDirty = true;
  } catch (e) { alert(e.message); t.disabled = false; }
});

// ------------------------------------------------------------ job detail
export let openJobId = null;

export async function openJob(id) {
  openJobId = id;
  if (nav.page !== 'jobs') location.hash = '#jobs';
  await renderJobDetail();
}

export async function renderJobDetail() {
  const box = $('job-detail');
  if (!openJobId) { box.classList.add('hidden'); return; }
  let j;
  try { j = await api('GET', `/api/jobs/${encodeURIComponent(openJobId)}`); }
  catch (e) { box.innerHTML = `<div class="msg err">${esc(e.message)}</div>`; box.classList.remove('hidden'); return; }
  const st = stateName(j.state);
  const audit = j.cause && j.cause.audit;
  const skipped = (j.outcome && j.outcome.skipped) || [];
  const verified = j.outcome && j.outcome.verified;
  box.innerHTML = `<div class="toolbar"><h3>${esc(j.job.id)}</h3><span class="badge ${st}">${esc(st)}</span>
      <span class="muted">${esc(quantityText(j.job.quantity))} · ${esc(j.job.store)} aisle ${j.job.shelf.aisle} bay ${j.job.shelf.bay} board ${j.job.shelf.board}
      · ${esc(j.job.program.id)} v${j.job.program.version} · priority ${j.job.priority} · created ${esc(dateTime(j.job.created_ms))}</span>
      <span class="grow"></span><button type="button" id="job-detail-close">close</button></div>
    ${audit ? `<p class="muted">queued by audit ${esc(audit.audit)}, which saw ${audit.filled} of ${audit.slots} slots filled</p>` : ''}
    ${j.waiting ? `<p class="muted">not assigned yet: ${esc(j.waiting)}</p>` : ''}
    <ol class="timeline" id="job-timeline">${j.history.map(t => `<li data-state="${esc(stateName(t.state))}"><time>${esc(dateTime(t.at_ms))}</time> ${esc(stateText(t.state))}</li>`).join('')}</ol>
    <p>${j.job.quantity === 'Audit' ? 'an audit: it places nothing' : `placed ${j.progress.placed} of ${j.progress.total || 'the shelf'}`}${verified != null ? ` · the final look saw ${verified} on their slots` : ''}</p>
    ${skipped.length ? `<ul class="skipped">${skipped.map(s => `<li>row ${s.slot.row}, column ${s.slot.column}, stack ${s.slot.stack}: ${esc(s.reason)}</li>`).join('')}</ul>` : ''}`;
  box.classList.remove('hidden');
  $('job-detail-close').onclick = () => { openJobId = null; box.classList.add('hidden'); };
}
