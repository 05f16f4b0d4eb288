// The shelf-fleet dashboard: nine pages over the coordinator's JSON API,
// kept live by the /api/events stream. No framework and nothing fetched
// from outside the coordinator.

import { downloadWithToken, signIn, signOut, streamEvents } from './session.js';
import { $, api, cspViolations, esc, model, nav, rowsText, scheduleRender, setRenderer, stateName, stateReason, stateRobot } from './core.js';
import { layoutOf, pictures, shelfPicture } from './pictures.js';
import { renderCharts } from './charts.js';
import { renderChain } from './chain-page.js';
import { openJob, renderAlerts, renderJobDetail } from './follow-up.js';
import { renderAdmin, renderMap } from './store-pages.js';
import { programCache, renderShelfDetail, renderShelves } from './shelves-page.js';
import { ACTION_NAMES, SOURCE_NAMES, fillTeachSetup, teach } from './teach.js';

async function loadRobots() {
  const list = await api('GET', '/api/robots');
  model.robots = new Map(list.map(r => [r.robot, r]));
}

// Each store at a glance (what headquarters watches per site): loaded with
// the fleet page and refreshed by the 10 s safety net, not on every event.
async function loadSites() {
  model.sites = await api('GET', '/api/sites');
}

function renderSites() {
  const ago = ms => { const s = Math.max(0, Math.round((Date.now() - ms) / 1000)); return s < 120 ? `${s} s ago` : `${Math.round(s / 60)} min ago`; };
  $('sites').innerHTML = (model.sites || []).map(s => `<tr><td>${esc(s.store)}</td><td>${s.robots}</td><td>${s.robots_online}</td>
    <td>${s.open_jobs}</td><td>${s.low_shelves ? `<span class="badge fault">${s.low_shelves}</span>` : 0}</td>
    <td>${s.last_contact_ms == null ? 'never' : ago(s.last_contact_ms)}</td></tr>`).join('') || '<tr><td colspan="6">No stores yet: import a layout.</td></tr>';
}

function connectEvents() {
  streamEvents('/api/events', (name, data) => {
    if (name !== 'fleet') return;
    const u = JSON.parse(data);
    for (const r of u.robots) model.robots.set(r.robot, r);
    if (u.jobs.length) model.jobsDirty = true;
    if ((u.shelves && u.shelves.length) || (u.shelves_removed && u.shelves_removed.length)) model.shelvesDirty = true;
    if (u.programs) { model.programsDirty = true; programCache.clear(); }
    if (u.resync) { loadRobots().then(scheduleRender); model.jobsDirty = model.programsDirty = model.shelvesDirty = true; }
    scheduleRender();
  }, on => $('live').classList.toggle('on', on));
}

function summary() {
  const robots = [...model.robots.values()];
  const online = robots.filter(r => r.status !== 'Offline').length;
  const working = robots.filter(r => r.status === 'Working').length;
  $('summary').textContent = `${robots.length} robot${robots.length === 1 ? '' : 's'} · ${online} online · ${working} working`;
}

// ------------------------------------------------------------ fleet page
const ROBOTS_PER_PAGE = 48;
let robotPage = 0;

function renderFleet() {
  renderSites();
  const store = $('robot-store').value, status = $('robot-status').value, q = $('robot-search').value.trim().toLowerCase();
  const robots = [...model.robots.values()].sort((a, b) => a.robot.localeCompare(b.robot));
  const stores = [...new Set(robots.map(r => r.store))].sort();
  const storeSel = $('robot-store');
  if (storeSel.options.length - 1 !== stores.length) {
    storeSel.innerHTML = '<option value="">all stores</option>' + stores.map(s => `<option value="${esc(s)}">${esc(s)}</option>`).join('');
    storeSel.value = store;
  }
  const counts = {};
  for (const r of robots) counts[r.status.toLowerCase()] = (counts[r.status.toLowerCase()] || 0) + 1;
  $('robot-counts').innerHTML = Object.entries(counts).map(([k, v]) => `<span class="badge ${k}">${v} ${k}</span>`).join('');
  const shown = robots.filter(r => (!store || r.store === store) && (!status || r.status.toLowerCase() === status) && (!q || r.robot.toLowerCase().includes(q)));
  const pages = Math.max(1, Math.ceil(shown.length / ROBOTS_PER_PAGE));
  robotPage = Math.min(robotPage, pages - 1);
  $('robot-page').textContent = `${shown.length} shown · page ${robotPage + 1}/${pages}`;
  $('robots').innerHTML = shown.slice(robotPage * ROBOTS_PER_PAGE, (robotPage + 1) * ROBOTS_PER_PAGE).map(r => {
    const st = r.status.toLowerCase();
    const pct = r.progress.total ? Math.round(100 * r.progress.placed / r.progress.total) : 0;
    const job = r.current_job ? `job ${esc(r.current_job[0])} · ${r.progress.placed}/${r.progress.total} placed` : 'no job';
    const action = st === 'offline' ? '' : st === 'paused'
      ? `<button class="needs-operator" data-resume="${esc(r.robot)}">resume</button>` : `<button class="needs-operator" data-pause="${esc(r.robot)}">pause</button>`;
    return `<div class="card ${st}" data-robot="${esc(r.robot)}">
      <div class="name"><span>${esc(r.robot)}</span><span class="badge ${st}">${st}</span></div>
      <div class="meta">${esc(r.store)} · aisle ${r.aisle} · battery ${Math.round(r.battery * 100)}%</div>
      <div class="meta">${job}</div><progress class="bar" max="100" value="${pct}"></progress>
      <div class="meta actions">${action}</div></div>`;
  }).join('');
}

$('robots').addEventListener('click', async ev => {
  const pause = ev.target.dataset.pause, resume = ev.target.dataset.resume;
  if (!pause && !resume) return;
  ev.target.disabled = true;
  try { await api('POST', `/api/robots/${encodeURIComponent(pause || resume)}/${pause ? 'pause' : 'resume'}`); }
  catch (e) { alert(e.message); }
});
for (const id of ['robot-store', 'robot-status']) $(id).addEventListener('change', () => { robotPage = 0; renderFleet(); });
$('robot-search').addEventListener('input', () => { robotPage = 0; renderFleet(); });
$('robot-prev').onclick = () => { robotPage = Math.max(0, robotPage - 1); renderFleet(); };
$('robot-next').onclick = () => { robotPage += 1; renderFleet(); };

// ------------------------------------------------------------ jobs page
const JOBS_PER_PAGE = 25;
let jobOffset = 0;

async function renderJobs() {
  if (!model.jobsDirty) return;
  model.jobsDirty = false;
  const state = $('job-state').value;
  const q = new URLSearchParams({ offset: jobOffset, limit: JOBS_PER_PAGE });
  if (state) q.set('state', state);
  const page = await api('GET', `/api/jobs?${q}`);
  const pages = Math.max(1, Math.ceil(page.total / JOBS_PER_PAGE));
  $('job-page').textContent = `${page.total} jobs · page ${Math.floor(jobOffset / JOBS_PER_PAGE) + 1}/${pages}`;
  $('jobs').innerHTML = page.jobs.map(j => {
    const st = stateName(j.state);
    const ended = ['completed', 'failed', 'cancelled'].includes(st);
    const robot = stateRobot(j.state) || (j.waiting ? `<span class="history">${esc(j.waiting)}</span>` : '');
    const why = stateReason(j.state);
    const audit = j.cause && j.cause.audit;
    const cause = audit ? `<div class="history">from audit ${esc(audit.audit)}: ${audit.filled}/${audit.slots} filled</div>` : '';
    return `<tr data-job="${esc(j.job.id)}" data-state="${st}">
      <td><a href="#jobs" data-open-job="${esc(j.job.id)}">${esc(j.job.id)}</a>${j.job.quantity === 'Audit' ? ' <span class="badge queued">audit</span>' : ''}${cause}</td><td>${esc(j.job.store)}</td>
      <td>${j.job.shelf.aisle}/${j.job.shelf.bay}/${j.job.shelf.board}</td>
      <td>${esc(j.job.program.id)} v${j.job.program.version}</td>
      <td><span class="badge ${st}">${st}</span>${why ? `<div class="history">${esc(why)}</div>` : ''}</td>
      <td class="num">${j.job.priority}</td><td>${robot}</td>
      <td class="num">${j.job.quantity === 'Audit' ? 'audit' : `${j.progress.placed}/${j.progress.total || (j.job.quantity.Items ?? 'fill')}`}</td>
      <td class="num">${esc(new Date(j.job.created_ms).toLocaleString())}</td>
      <td>${ended ? (st === 'completed' ? '' : `<button class="needs-operator" data-retry="${esc(j.job.id)}">retry</button>`) : `<button class="needs-operator" data-cancel="${esc(j.job.id)}">cancel</button>`}</td></tr>`;
  }).join('');
}

$('jobs').addEventListener('click', async ev => {
  if (ev.target.dataset.openJob) { ev.preventDefault(); openJob(ev.target.dataset.openJob); return; }
  const { cancel, retry } = ev.target.dataset;
  const id = cancel || retry;
  if (!id) return;
  ev.target.disabled = true;
  try {
    const r = await api('POST', `/api/jobs/${encodeURIComponent(id)}/${cancel ? 'cancel' : 'retry'}`);
    if (retry) { const msg = $('job-msg'); msg.className = 'msg ok'; msg.textContent = `job ${r.job} queued (a retry of ${id})`; msg.dataset.job = r.job; jobOffset = 0; }
    model.jobsDirty = true; renderJobs();
  } catch (e) { alert(e.message); ev.target.disabled = false; }
});
$('job-state').onchange = () => { jobOffset = 0; model.jobsDirty = true; renderJobs(); };
$('job-prev').onclick = () => { jobOffset = Math.max(0, jobOffset - JOBS_PER_PAGE); model.jobsDirty = true; renderJobs(); };
$('job-next').onclick = () => { jobOffset += JOBS_PER_PAGE; model.jobsDirty = true; renderJobs(); };
$('job-mode').onchange = () => $('job-items-label').classList.toggle('hidden', $('job-mode').value !== 'items');

async function fillJobForm() {
  const programs = await api('GET', '/api/programs');
  const sel = $('job-program'), keep = sel.value;
  sel.innerHTML = programs.map(p => `<option value="${esc(p.id)}">${esc(p.id)} (${esc(p.product)}, v${p.latest_version})</option>`).join('');
  if (keep) sel.value = keep;
  const stores = (await api('GET', '/api/stores')).map(s => s.store);
  const ss = $('job-store'), keepStore = ss.value;
  ss.innerHTML = stores.map(s => `<option value="${esc(s)}">${esc(s)}</option>`).join('');
  if (keepStore) ss.value = keepStore;
}

$('job-form').addEventListener('submit', async ev => {
  ev.preventDefault();
  const f = new FormData(ev.target);
  const spec = {
    store: f.get('store'),
    // The board's size is the store layout's; the coordinator fills it in.
    shelf: { aisle: +f.get('aisle'), bay: +f.get('bay'), board: +f.get('board'), geometry: { width_m: 1.0, depth_m: 0.4, clearance_m: 0.35 } },
    program: f.get('program'), program_version: null,
    quantity: f.get('mode') === 'fill' ? 'Fill' : { Items: +f.get('items') },
    priority: +f.get('priority'), not_before_ms: null, deadline_ms: null,
  };
  const msg = $('job-msg');
  try {
    const r = await api('POST', '/api/jobs', spec);
    msg.className = 'msg ok'; msg.textContent = `job ${r.job} queued`; msg.dataset.job = r.job;
    model.jobsDirty = true; jobOffset = 0; renderJobs();
  } catch (e) { msg.className = 'msg err'; msg.textContent = e.message; }
});

// ------------------------------------------------------------ programs page
const STANDARD_SHELF = { width_m: 1.0, depth_m: 0.4, clearance_m: 0.35 };

async function renderPrograms() {
  if (!model.programsDirty) return;
  model.programsDirty = false;
  const list = await api('GET', '/api/programs');
  const cards = await Promise.all(list.map(async s => {
    const versions = await api('GET', `/api/programs/${encodeURIComponent(s.id)}/versions`);
    const p = versions[versions.length - 1];
    const pic = await layoutOf(p.goal, p.product, STANDARD_SHELF);
    // The robot's check when it was taught (404: uploaded or imported).
    const reach = await api('GET', `/api/programs/${encodeURIComponent(p.id)}/reach?version=${p.version}`).catch(() => null);
    const prov = p.provenance;
    const history = versions.slice().reverse().map(v => `<div>v${v.version}: ${esc(rowsText(v.goal.rows))} × ${v.goal.columns} × ${v.goal.stacks}
      · taught by ${esc(v.provenance.robot)} in ${esc(v.provenance.store)} ${new Date(v.provenance.taught_at_ms).toLocaleString()}${v.provenance.parent_version ? ` (revises v${v.provenance.parent_version})` : ''}
      · <a href="#programs" data-download="/api/programs/${encodeURIComponent(v.id)}?version=${v.version}" data-file="${esc(v.id)}-v${v.version}.json">json</a></div>`).join('');
    return `<div class="card idle" data-program="${esc(p.id)}">
      <div class="name"><span>${esc(p.id)}</span><span class="badge">v${p.version}</span></div>
      <div class="meta">${esc(p.product.name)} (${esc(p.product.shape)}, ${Math.round(p.product.width_m * 1000)}×${Math.round(p.product.depth_m * 1000)}×${Math.round(p.product.height_m * 1000)} mm) · ${esc(pic.label)}</div>
      <div class="meta">${p.actions.map(a => {
        const o = reach && reach.actions.find(o => o.name === a.name);
        return `${esc(ACTION_NAMES[a.name] || a.name)} (${esc(o ? SOURCE_NAMES[o.source] || o.source : 'imported')})`;
      }).join(', ')} · last taught by ${esc(prov.robot)}</div>
      <div class="meta reach-summary">${reach ? (reach.checked ? `reach: ${reach.slots - reach.unreached.length} of ${reach.slots} slots on the taught ${reach.shelf.width_m} × ${reach.shelf.depth_m} m shelf${reach.accepted_partial ? ' (saved as partial)' : ''}` : 'reach: not checked (no arm model)') : 'reach: not checked on a robot'}</div>
      ${pictures(STANDARD_SHELF, p.product, pic, pic.slots.length, 300)}
      <details class="history"><summary>${versions.length} version${versions.length > 1 ? 's' : ''}</summary>${history}</details></div>`;
  }));
  $('programs').innerHTML = cards.join('') || '<p>No programs yet: teach one.</p>';
}

// ------------------------------------------------------------ routing
async function render() {
  summary();
  try {
    if (nav.page === 'fleet') renderFleet();
    else if (nav.page === 'jobs') { const dirty = model.jobsDirty; await renderJobs(); if (dirty) await renderJobDetail(); }
    else if (nav.page === 'shelves') { const dirty = model.shelvesDirty; await renderShelves(); if (dirty) await renderShelfDetail(); }
    else if (nav.page === 'charts') await renderCharts();
    else if (nav.page === 'programs') await renderPrograms();
    else if (nav.page === 'map') await renderMap();
    else if (nav.page === 'chain') await renderChain();
    else if (nav.page === 'admin' && model.adminDirty) { model.adminDirty = false; await renderAdmin(); }
  } catch (e) { $('summary').textContent = `error: ${e.message}`; }
  renderAlerts();
}

async function show(name) {
  nav.page = ['fleet', 'jobs', 'shelves', 'map', 'charts', 'programs', 'chain', 'teach', 'admin'].includes(name) ? name : 'fleet';
  model.adminDirty = true;
  for (const s of document.querySelectorAll('.page')) s.classList.toggle('hidden', s.id !== `page-${nav.page}`);
  for (const a of document.querySelectorAll('#nav a')) a.classList.toggle('active', a.dataset.page === nav.page);
  model.jobsDirty = model.shelvesDirty = model.programsDirty = true;
  if (nav.page === 'jobs') await fillJobForm().catch(e => { $('job-msg').textContent = e.message; });
  if (nav.page === 'charts') renderCharts(true).catch(e => { $('charts').textContent = e.message; });
  if (nav.page === 'fleet') await loadSites().catch(() => {});
  if (nav.page === 'teach') await fillTeachSetup().catch(e => { $('teach-msg').textContent = e.message; });
  render();
}

setRenderer(render);
// For the browser tests and a curious console: what the policy blocked,
// the teaching session, the shelf picture.
window.shelfFleet = { cspViolations, teach, shelfPicture };

window.addEventListener('hashchange', () => show(location.hash.slice(1)));
// Program downloads carry the token.
document.addEventListener('click', ev => {
  const link = ev.target.closest('[data-download]');
  if (!link) return;
  ev.preventDefault();
  downloadWithToken(link.dataset.download, link.dataset.file).catch(e => alert(e.message));
});
$('logout').onclick = () => signOut('Signed out.');
let booted = false;
window.addEventListener('shelf-signed-in', () => {
  if (!booted) return;
  loadRobots().then(scheduleRender).catch(() => {});
  show(location.hash.slice(1));
});

(async () => {
  await signIn();
  booted = true;
  try { await loadRobots(); } catch (e) { $('summary').textContent = 'coordinator unreachable'; }
  connectEvents();
  await show(location.hash.slice(1));
  // A slow safety net besides the event stream (e.g. behind a proxy that
  // buffers it): refresh the visible page every 10 s.
  setInterval(() => { model.jobsDirty = model.shelvesDirty = true; if (nav.page === 'fleet') Promise.all([loadRobots(), loadSites()]).then(scheduleRender).catch(() => {}); else scheduleRender(); }, 10000);
})();
