// Charts for the dashboard, drawn as SVG by our own code (the
// Content-Security-Policy loads nothing from elsewhere): the charts page
// (per store its mean shelf fill, items placed and shelves to restock,
// per robot its charge, from the coordinator's bounded history at
// /api/history) and a shelf's fill over time. Uses app.js's api, esc, $.

import { $, api, esc } from './core.js';

export const clock = (ms, seconds) => new Date(ms).toLocaleTimeString([], seconds ? {} : { hour: '2-digit', minute: '2-digit' });

// A line chart of `series` ([{ name, values }], a value per x, null for a
// gap) over the times `xs` (ms). `step` draws a value as held until the
// next; `yMax` fixes the scale (else the largest value); `unit` labels it.
export function lineChart({ xs, series, yMax, unit = '', step = false, width = 560, height = 170, label }) {
  const L = 40, R = 10, T = 10, B = 22;
  const values = series.flatMap(s => s.values.filter(v => v != null));
  const top = yMax ?? Math.max(1, ...values);
  const t0 = xs.length ? xs[0] : 0, t1 = xs.length > 1 ? xs[xs.length - 1] : t0 + 1;
  const x = t => L + ((t - t0) / Math.max(1, t1 - t0)) * (width - L - R);
  const y = v => T + (height - T - B) * (1 - v / top);
  const out = [`<svg class="chart" width="${width}" height="${height}" viewBox="0 0 ${width} ${height}" role="img" aria-label="${esc(label || '')}">`];
  for (const v of [0, top / 2, top]) {
    out.push(`<line class="gridline" x1="${L}" x2="${width - R}" y1="${y(v)}" y2="${y(v)}"/>`,
      `<text class="axis" x="${L - 4}" y="${y(v) + 4}" text-anchor="end">${Math.round(v * 10) / 10}${unit}</text>`);
  }
  // Seconds on the axis when the span is under ten minutes.
  const short = t1 - t0 < 600000;
  if (xs.length) {
    out.push(`<text class="axis" x="${L}" y="${height - 6}">${esc(clock(t0, short))}</text>`,
      `<text class="axis" x="${width - R}" y="${height - 6}" text-anchor="end">${esc(clock(t1, short))}</text>`);
  }
  series.forEach((s, k) => {
    let d = '', open = false;
    s.values.forEach((v, i) => {
      if (v == null || xs[i] == null) { open = false; return; }
      if (!open) d += `M${x(xs[i]).toFixed(1)},${y(v).toFixed(1)}`;
      else d += step ? `H${x(xs[i]).toFixed(1)}V${y(v).toFixed(1)}` : `L${x(xs[i]).toFixed(1)},${y(v).toFixed(1)}`;
      open = true;
    });
    const dots = s.values.length <= 60
      ? s.values.map((v, i) => (v == null ? '' : `<circle class="dot" cx="${x(xs[i]).toFixed(1)}" cy="${y(v).toFixed(1)}" r="2.5"><title>${esc(s.name)} ${esc(clock(xs[i], true))}: ${v}${unit}</title></circle>`)).join('')
      : '';
    out.push(`<g class="series c${k % 6}" data-series="${esc(s.name)}"><path d="${d}"/>${dots}</g>`);
  });
  out.push('</svg>');
  const legend = series.length > 1 || series[0]?.name
    ? `<div class="legend">${series.map((s, k) => `<span class="key c${k % 6}"></span>${esc(s.name)}`).join(' ')}</div>`
    : '';
  return out.join('') + legend;
}

// ------------------------------------------------------------ charts page
export let chartsAt = 0;

export async function renderCharts(force) {
  if (!force && Date.now() - chartsAt < 5000) return;
  chartsAt = Date.now();
  const sel = $('charts-store');
  const stores = await api('GET', '/api/stores');
  if (sel.options.length - 1 !== stores.length) {
    const keep = sel.value;
    sel.innerHTML = '<option value="">every store</option>' + stores.map(s => `<option value="${esc(s.store)}">${esc(s.store)}</option>`).join('');
    sel.value = keep;
  }
  const q = sel.value ? `?store=${encodeURIComponent(sel.value)}` : '';
  const h = await api('GET', `/api/history${q}`);
  const xs = Array.from({ length: h.samples }, (_, i) => h.first_ms + i * h.interval_ms);
  const every = h.interval_ms >= 60000 ? `${Math.round(h.interval_ms / 60000)} min` : h.interval_ms >= 1000 ? `${Math.round(h.interval_ms / 1000)} s` : `${h.interval_ms} ms`;
  const stores_ = h.stores.filter(s => s.fill_pct.some(v => v != null) || s.placed.some(v => v > 0));
  const panel = (id, title, chart) => `<div class="panel chart-panel" id="${id}"><h3>${esc(title)}</h3>${chart}</div>`;
  $('charts').innerHTML = h.samples === 0
    ? '<p>No sample yet: the first is taken within a minute of the start.</p>'
    : [
      `<p class="muted">A sample every ${every} since ${esc(new Date(h.first_ms).toLocaleString())} (${h.samples} kept; the coordinator keeps the newest, and starts again after a restart).</p>`,
      panel('chart-fill', 'Mean shelf fill per store', lineChart({ xs, series: stores_.map(s => ({ name: s.store, values: s.fill_pct })), yMax: 100, unit: ' %', label: 'mean shelf fill' })),
      panel('chart-placed', `Items placed per ${every}`, lineChart({ xs, series: stores_.map(s => ({ name: s.store, values: s.placed })), label: 'items placed' })),
      panel('chart-restock', 'Shelves to restock', lineChart({ xs, series: stores_.map(s => ({ name: s.store, values: s.to_restock })), step: true, label: 'shelves to restock' })),
      panel('chart-battery', 'Charge per robot', h.robots.length
        ? lineChart({ xs, series: h.robots.map(r => ({ name: r.robot, values: r.battery_pct })), yMax: 100, unit: ' %', label: 'robot charge' })
        : '<p class="muted">No robot online in this period.</p>'),
    ].join('');
}
$('charts-store').onchange = () => renderCharts(true);
