// The chain page: what this site knows of its chain (GET /api/chain): the
// library and its fingerprint, every other site heard from with the stores
// it serves, and the conflicts an admin has to settle (one program version
// made at two sites while they were cut off from each other).

import { $, api, esc } from './core.js';

const ago = ms => { const s = Math.max(0, Math.round((Date.now() - ms) / 1000)); return s < 120 ? `${s} s ago` : s < 7200 ? `${Math.round(s / 60)} min ago` : `${Math.round(s / 3600)} h ago`; };

export async function renderChain() {
  const chain = await api('GET', '/api/chain');
  $('chain-summary').innerHTML = chain.linked
    ? `Site <b>${esc(chain.site)}</b>: <b>${chain.library_versions}</b> program versions (${chain.adopted} from other sites), library fingerprint <code>${esc(chain.fingerprint.slice(0, 12))}</code>; the prior counts ${chain.prior_programs} programs over the chain.`
    : `Site <b>${esc(chain.site)}</b> is not linked to a chain (configure <code>chain</code>, see docs/DEPLOYMENT.md); its library holds ${chain.library_versions} program versions.`;
  $('chain-peers').innerHTML = chain.peers.map(p => `<tr><td>${esc(p.site)}</td><td>${ago(p.heard_ms)}</td><td>${p.library_versions}</td>
    <td>${p.in_step ? '<span class="badge idle">in step</span>' : '<span class="badge fault">catching up</span>'}</td>
    <td>${p.summaries.map(s => `${esc(s.store)}: ${s.robots_online}/${s.robots} robots online, ${s.open_jobs} open jobs${s.low_shelves ? `, <span class="badge fault">${s.low_shelves} low</span>` : ''}`).join('<br>') || '—'}</td></tr>`).join('')
    || `<tr><td colspan="5">${chain.linked ? 'No other site heard yet.' : 'No chain.'}</td></tr>`;
  $('chain-conflicts').innerHTML = chain.conflicts.map(c => `<li><b>${esc(c.program)}</b> v${c.version} was made at ${c.origins.map(esc).join(' and ')}
    while they were cut off; both are kept. ${esc(c.running)}'s runs here. Settle it by teaching or uploading the next version, which reaches every site.</li>`).join('')
    || '<li>No conflicts: every version in the library was made once.</li>';
}
