// suitgraph dashboard: plain JS + SVG, no library, no build step.
// Live updates poll /v1/outcomes and /v1/selections with an id cursor every
// 2 s: EventSource cannot send a bearer header, and polling with a cursor
// costs one indexed query per resource when nothing changed. Every GET
// sends the ETag of the answer it last got for that URL as If-None-Match;
// a 304 means nothing changed, so nothing is transferred or redrawn.
'use strict';

const TOKEN_KEY = 'suitgraph.token';
const POLL_MS = 2000;
const S = {
  token: sessionStorage.getItem(TOKEN_KEY),
  role: null,
  actions: [],
  action: null,
  mode: 'default',
  tree: null,
  treeKey: null,
  expanded: new Set(['0']),
  lastOutcome: 0,
  lastSelection: 0,
  feed: [],
  route: null,
};

const $ = (sel, root = document) => root.querySelector(sel);
const esc = (v) => String(v ?? '').replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[c]));
const fmt = (x, d = 3) => (x === null || x === undefined ? '–' : Number(x).toFixed(d));
const cursorAfter = (id) => btoa(String(id)).replace(/=+$/, '');
const qs = (o) => Object.entries(o).filter(([, v]) => v !== undefined && v !== null && v !== '')
  .map(([k, v]) => `${encodeURIComponent(k)}=${encodeURIComponent(v)}`).join('&');

class AuthNeeded extends Error {}

// The last ETag and body per GET URL, oldest first (a Map keeps insertion
// order), bounded so that a long session with moving cursors stays small.
const ETAGS = new Map();
const ETAG_ENTRIES = 64;
// Counts the GETs answered 304, for the browser test.
S.notModified = 0;

async function api(path, opts = {}) {
  const method = opts.method || 'GET';
  const headers = Object.assign({ accept: 'application/json' }, opts.headers || {});
  if (S.token) headers.authorization = `Bearer ${S.token}`;
  if (opts.body !== undefined) headers['content-type'] = 'application/json';
  const key = `${S.token || ''} ${path}`;
  const known = method === 'GET' ? ETAGS.get(key) : undefined;
  if (known) headers['if-none-match'] = known.tag;
  // no-store: the page does its own revalidation, so that a 304 reaches it
  // instead of being turned into a 200 by the browser's cache.
  const r = await fetch(path, { method, headers, cache: 'no-store', body: opts.body === undefined ? undefined : JSON.stringify(opts.body) });
  if (r.status === 401) {
    showLogin(S.token ? 'That token was not accepted.' : '');
    throw new AuthNeeded();
  }
  if (r.status === 304 && known) {
    S.notModified += 1;
    if (opts.fresh) opts.fresh.changed = false;
    return known.body;
  }
  if (opts.fresh) opts.fresh.changed = true;
  const body = r.headers.get('content-type')?.includes('json') ? await r.json() : await r.text();
  const tag = r.headers.get('etag');
  if (method === 'GET' && r.ok && tag) {
    ETAGS.delete(key);
    ETAGS.set(key, { tag, body });
    if (ETAGS.size > ETAG_ENTRIES) ETAGS.delete(ETAGS.keys().next().value);
  }
  if (!r.ok) {
    const e = new Error(body?.detail || `${r.status} ${r.statusText}`);
    e.status = r.status;
    e.problem = body;
    throw e;
  }
  return body;
}

function showLogin(message) {
  $('#login').hidden = false;
  $('#view').hidden = true;
  $('#login-error').textContent = message || '';
  $('#token').focus();
}

$('#login').addEventListener('submit', (ev) => {
  ev.preventDefault();
  S.token = $('#token').value.trim();
  sessionStorage.setItem(TOKEN_KEY, S.token);
  $('#token').value = '';
  start();
});

$('#logout').addEventListener('click', () => {
  sessionStorage.removeItem(TOKEN_KEY);
  S.token = null;
  location.reload();
});

// ---- routing -------------------------------------------------------------

function parseRoute() {
  const [path, query] = location.hash.replace(/^#\/?/, '').split('?');
  const [view, ...rest] = path.split('/');
  return { view: view || 'overview', arg: rest.length ? decodeURIComponent(rest.join('/')) : null, query: new URLSearchParams(query || '') };
}

function go(view, arg) {
  location.hash = `#/${view}${arg !== null && arg !== undefined ? '/' + encodeURIComponent(arg) : ''}`;
}

async function render() {
  const route = parseRoute();
  // A new view starts at the top; a live redraw of the same one keeps its place.
  if (!S.route || S.route.view !== route.view || S.route.arg !== route.arg) window.scrollTo(0, 0);
  S.route = route;
  document.querySelectorAll('header nav a').forEach((a) => a.classList.toggle('active', a.dataset.view === route.view));
  const views = { overview: renderOverview, ontology: renderOntology, object: renderObject, model: renderModel };
  const view = views[route.view] || renderOverview;
  try {
    await view(route);
    if (!S.rendered) {
      S.rendered = true;
      // After the next frame, so that the mark follows layout and paint;
      // tests/dashboard.rs reads it to measure the first meaningful render.
      requestAnimationFrame(() => setTimeout(() => performance.mark('suitgraph:first-render', { detail: route.view }), 0));
    }
  } catch (e) {
    if (e instanceof AuthNeeded) return;
    $('#view').innerHTML = `<section class="wide"><h2>Could not load this view</h2><p class="error">${esc(e.message)}</p></section>`;
  }
}

// ---- plots ---------------------------------------------------------------

function lgamma(x) {
  // Lanczos approximation (g = 7, n = 9), accurate to ~1e-13 for x > 0.
  const c = [0.99999999999980993, 676.5203681218851, -1259.1392167224028, 771.32342877765313,
    -176.61502916214059, 12.507343278686905, -0.13857109526572012, 9.9843695780195716e-6, 1.5056327351493116e-7];
  if (x < 0.5) return Math.log(Math.PI / Math.abs(Math.sin(Math.PI * x))) - lgamma(1 - x);
  x -= 1;
  let a = c[0];
  const t = x + 7.5;
  for (let i = 1; i < 9; i++) a += c[i] / (x + i);
  return 0.5 * Math.log(2 * Math.PI) + (x + 0.5) * Math.log(t) - t + Math.log(a);
}

function betaPdf(x, a, b) {
  if (x <= 0 || x >= 1) return 0;
  return Math.exp((a - 1) * Math.log(x) + (b - 1) * Math.log(1 - x) + lgamma(a + b) - lgamma(a) - lgamma(b));
}

const COLORS = ['#2f6fd1', '#c0392b', '#1f7a4d', '#b7791f', '#7b3fb5', '#16808f', '#d35400', '#555'];

function densityPlot(cands, tau) {
  const W = 640, H = 240, L = 36, R = 10, T = 10, B = 28;
  const xs = Array.from({ length: 201 }, (_, i) => 0.0025 + i * 0.995 / 200);
  const curves = cands.map((c) => xs.map((x) => betaPdf(x, c.alpha, c.beta)));
  const ymax = Math.max(1e-9, ...curves.flat().filter(Number.isFinite));
  const px = (x) => L + x * (W - L - R);
  const py = (y) => H - B - (Math.min(y, ymax) / ymax) * (H - T - B);
  let out = `<svg viewBox="0 0 ${W} ${H}" role="img" aria-label="Beta densities of the candidates">`;
  out += `<line x1="${L}" y1="${H - B}" x2="${W - R}" y2="${H - B}" stroke="#999"/>`;
  for (let i = 0; i <= 10; i += 2) out += `<text x="${px(i / 10)}" y="${H - 10}" text-anchor="middle">${i / 10}</text>`;
  out += `<text x="4" y="${T + 8}">density</text>`;
  if (tau !== undefined) out += `<line x1="${px(tau)}" y1="${T}" x2="${px(tau)}" y2="${H - B}" stroke="#999" stroke-dasharray="4 3"/><text x="${px(tau) + 3}" y="${T + 10}">τ ${tau}</text>`;
  curves.forEach((ys, k) => {
    const d = ys.map((y, i) => `${i ? 'L' : 'M'}${px(xs[i]).toFixed(1)},${py(y).toFixed(1)}`).join('');
    out += `<path d="${d}" fill="none" stroke="${COLORS[k % COLORS.length]}" stroke-width="2"><title>${esc(cands[k].name)}</title></path>`;
  });
  out += '</svg><p class="legend">' + cands.map((c, k) => `<span class="c${k % COLORS.length}">■ ${esc(c.name)}</span>`).join('') + '</p>';
  return out;
}

function ratePlot(buckets) {
  if (!buckets.length) return '<p class="muted">No outcomes yet.</p>';
  const W = 640, H = 200, L = 36, R = 10, T = 10, B = 36;
  const n = buckets.length;
  const bw = (W - L - R) / n;
  const maxN = Math.max(...buckets.map((b) => b.successes + b.failures));
  let out = `<svg viewBox="0 0 ${W} ${H}" role="img" aria-label="Success rate over time">`;
  for (const y of [0, 0.5, 1]) {
    const yy = H - B - y * (H - T - B);
    out += `<line x1="${L}" y1="${yy}" x2="${W - R}" y2="${yy}" stroke="#e3e7ec"/><text x="4" y="${yy + 4}">${y * 100}%</text>`;
  }
  const pts = buckets.map((b, i) => {
    const total = b.successes + b.failures;
    const x = L + (i + 0.5) * bw;
    const h = (total / maxN) * (H - T - B) * 0.3;
    out += `<rect x="${(x - bw * 0.35).toFixed(1)}" y="${(H - B - h).toFixed(1)}" width="${(bw * 0.7).toFixed(1)}" height="${h.toFixed(1)}" fill="#dfe7f3"><title>${esc(b.bucket)}: ${b.successes} of ${total}</title></rect>`;
    return [x, H - B - (b.successes / total) * (H - T - B)];
  });
  out += `<path d="${pts.map((p, i) => `${i ? 'L' : 'M'}${p[0].toFixed(1)},${p[1].toFixed(1)}`).join('')}" fill="none" stroke="#2f6fd1" stroke-width="2"/>`;
  pts.forEach((p) => { out += `<circle cx="${p[0].toFixed(1)}" cy="${p[1].toFixed(1)}" r="2.5" fill="#2f6fd1"/>`; });
  const label = (i) => `<text x="${L + (i + 0.5) * bw}" y="${H - 20}" text-anchor="middle">${esc(buckets[i].bucket.slice(5).replace('T', ' '))}</text>`;
  out += label(0);
  if (n > 1) out += label(n - 1);
  out += `<text x="${W - R}" y="${H - 4}" text-anchor="end">bars: outcomes per bucket (max ${maxN})</text></svg>`;
  return out;
}

// ---- views ---------------------------------------------------------------

const classLink = (c) => c ? `<a href="#/object/${encodeURIComponent(c.name)}" title="${esc(c.label || c.iri)}">${esc(c.name)}</a>` : '–';
const outcomeCell = (s) => s ? '<span class="ok">success</span>' : '<span class="fail">failure</span>';

function feedHtml() {
  if (!S.feed.length) return '<p class="muted">Nothing new since this page opened.</p>';
  return '<ul class="feed" id="feed-list">' + S.feed.slice(0, 30).map((f) => `<li>${f}</li>`).join('') + '</ul>';
}

async function renderOverview() {
  const a = S.action;
  const [actions, models, robots, pending, hist, hours] = await Promise.all([
    api('/v1/actions'),
    api(`/v1/models?${qs({ limit: 1000 })}`),
    api(`/v1/robots?${qs({ limit: 1000 })}`),
    api(`/v1/selections?${qs({ pending: true, limit: 100 })}`),
    api(`/v1/outcomes/histogram?${qs({ bucket: 'day', limit: 2000 })}`),
    a ? api(`/v1/outcomes/histogram?${qs({ bucket: S.bucket || 'minute', action: a, mode: S.mode, limit: 120 })}`) : null,
  ]);
  const blank = () => ({ models: 0, selections: 0, successes: 0, failures: 0 });
  const perAction = new Map(S.actions.map((x) => [x, blank()]));
  for (const m of models.items) {
    if (!perAction.has(m.action)) perAction.set(m.action, blank());
    perAction.get(m.action).models += 1;
  }
  for (const x of actions.items) {
    if (!perAction.has(x.action)) perAction.set(x.action, blank());
    perAction.get(x.action).selections = x.selections ?? 0;
  }
  const totals = await Promise.all([...perAction.keys()].map((x) => api(`/v1/outcomes/histogram?${qs({ bucket: 'day', action: x, limit: 2000 })}`)));
  [...perAction.keys()].forEach((x, i) => {
    for (const b of totals[i].buckets) { perAction.get(x).successes += b.successes; perAction.get(x).failures += b.failures; }
  });
  const all = hist.buckets.reduce((s, b) => s + b.successes + b.failures, 0);
  $('#view').innerHTML = `
  <section class="wide" id="actions-view"><h2>Actions in use</h2>
    <table><thead><tr><th>action</th><th class="num">models</th><th class="num">selections</th><th class="num">outcomes</th><th class="num">successes</th><th class="num">failures</th><th class="num">success rate</th></tr></thead><tbody>
    ${[...perAction].map(([x, v]) => `<tr><td><a href="#/ontology" data-action="${esc(x)}">${esc(x)}</a></td><td class="num">${v.models}</td><td class="num">${v.selections}</td><td class="num">${v.successes + v.failures}</td><td class="num">${v.successes}</td><td class="num">${v.failures}</td><td class="num">${v.successes + v.failures ? fmt(v.successes / (v.successes + v.failures), 2) : '–'}</td></tr>`).join('')}
    </tbody></table><p class="muted">${all} outcomes stored in all.</p></section>
  <section><h2>Success rate of ${esc(a || '–')} over time</h2>
    <label>Bucket <select id="bucket">${['minute', 'hour', 'day'].map((b) => `<option${(S.bucket || 'minute') === b ? ' selected' : ''}>${b}</option>`).join('')}</select></label>
    <div id="rate-plot">${hours ? ratePlot(hours.buckets) : '<p class="muted">No action yet.</p>'}</div></section>
  <section><h2>Live: new selections and outcomes</h2><div id="feed">${feedHtml()}</div></section>
  <section><h2>Models (${models.items.length})</h2><div class="scroll"><table><thead><tr><th>id</th><th>action</th><th>mode</th><th>class</th><th>name</th></tr></thead><tbody>
    ${models.items.map((m) => `<tr><td><a href="#/model/${m.id}">${m.id}</a></td><td>${esc(m.action)}</td><td>${esc(m.mode)}</td><td>${classLink(m.object_class)}</td><td>${esc(m.name)}</td></tr>`).join('')}
    </tbody></table></div></section>
  <section><h2>Robots</h2><div class="scroll"><table id="robots"><thead><tr><th>robot</th><th class="num">selections</th><th class="num">outcomes</th><th class="num">successes</th><th>last seen</th></tr></thead><tbody>
    ${robots.items.map((r) => `<tr><td>${esc(r.robot_id)}</td><td class="num">${r.selections}</td><td class="num">${r.outcomes}</td><td class="num">${r.successes}</td><td>${esc(r.last_seen || '–')}</td></tr>`).join('') || '<tr><td colspan="5" class="muted">none yet</td></tr>'}
    </tbody></table></div></section>
  <section><h2>Pending selections (${pending.items.length}${pending.next_cursor ? '+' : ''})</h2><div class="scroll"><table><thead><tr><th>id</th><th>action</th><th>object</th><th>model</th><th>robot</th><th>at</th></tr></thead><tbody>
    ${pending.items.map((s) => `<tr><td>${s.selection_id}</td><td>${esc(s.action)}</td><td>${classLink(s.object_class)}</td><td>${classLink(s.model_class)}</td><td>${esc(s.robot_id || '–')}</td><td>${esc(s.created_at)}</td></tr>`).join('') || '<tr><td colspan="6" class="muted">none</td></tr>'}
    </tbody></table></div></section>`;
  $('#bucket').addEventListener('change', (e) => { S.bucket = e.target.value; render(); });
  document.querySelectorAll('[data-action]').forEach((el) => el.addEventListener('click', () => setAction(el.dataset.action)));
}

async function loadTree() {
  const key = `${S.action}|${S.mode}|${S.version || 0}`;
  if (S.tree && S.treeKey === key) return S.tree;
  S.tree = await api(`/v1/taxonomy?${qs({ action: S.action, mode: S.action ? S.mode : undefined })}`);
  S.treeKey = key;
  const parent = new Array(S.tree.nodes.length).fill(-1);
  S.tree.nodes.forEach((n, i) => n.children.forEach((c) => { if (parent[c] < 0 && c !== 0) parent[c] = i; }));
  S.tree.parent = parent;
  if (S.expanded.size === 1) {
    // First view: the top three levels open.
    for (const c of S.tree.nodes[0].children) {
      S.expanded.add(`0/${c}`);
      for (const g of S.tree.nodes[c].children) S.expanded.add(`0/${c}/${g}`);
    }
  }
  return S.tree;
}

const STATUS_TEXT = {
  own_model: 'own model', generalised: 'generalised', new_model_needed: 'needs a new model',
  undecided: 'undecided', no_experience: 'no experience yet',
};

function statusBadge(st) {
  if (!st) return '';
  let text = STATUS_TEXT[st.kind] || st.kind;
  if (st.kind === 'generalised') text += `: ${st.best} ${fmt(st.mean, 2)}`;
  return `<span class="badge st-${esc(st.kind)}">${esc(text)}</span>`;
}

function treeItem(i, path) {
  const n = S.tree.nodes[i];
  const open = S.expanded.has(path);
  const has = n.children.length > 0;
  const kids = has && open ? `<ul role="group">${[...n.children].sort((x, y) => S.tree.nodes[x].name.localeCompare(S.tree.nodes[y].name)).map((c) => treeItem(c, `${path}/${c}`)).join('')}</ul>` : '';
  return `<li role="treeitem" tabindex="-1" data-path="${path}" data-node="${i}"${has ? ` aria-expanded="${open}"` : ''}><div class="row"><span class="twisty">${has ? (open ? '▾' : '▸') : '·'}</span><span class="name" title="${esc(n.label || n.iri)}">${esc(n.name)}</span>${statusBadge(n.status)}</div>${kids}</li>`;
}

function drawTree(focusPath) {
  const el = $('#tree');
  el.innerHTML = treeItem(0, '0');
  const target = (focusPath && el.querySelector(`[data-path="${focusPath}"]`)) || el.querySelector('[role=treeitem]');
  target.tabIndex = 0;
  if (focusPath) target.focus();
}

function visibleItems() { return [...$('#tree').querySelectorAll('[role=treeitem]')]; }

function onTreeKey(ev) {
  const item = ev.target.closest('[role=treeitem]');
  if (!item) return;
  const path = item.dataset.path;
  const items = visibleItems();
  const k = items.indexOf(item);
  const move = (to) => { if (to) { item.tabIndex = -1; to.tabIndex = 0; to.focus(); } };
  switch (ev.key) {
    case 'ArrowDown': move(items[k + 1]); break;
    case 'ArrowUp': move(items[k - 1]); break;
    case 'Home': move(items[0]); break;
    case 'End': move(items[items.length - 1]); break;
    case 'ArrowRight':
      if (item.getAttribute('aria-expanded') === 'false') { S.expanded.add(path); drawTree(path); } else move(item.querySelector('[role=treeitem]'));
      break;
    case 'ArrowLeft':
      if (item.getAttribute('aria-expanded') === 'true') { S.expanded.delete(path); drawTree(path); } else move(item.parentElement.closest('[role=treeitem]'));
      break;
    case 'Enter': go('object', S.tree.nodes[Number(item.dataset.node)].name); break;
    default: return;
  }
  ev.preventDefault();
}

function reveal(i) {
  const chain = [];
  for (let n = i; n > 0; n = S.tree.parent[n]) { chain.unshift(n); if (S.tree.parent[n] < 0) break; }
  let path = '0';
  for (const n of chain) { S.expanded.add(path); path += `/${n}`; }
  drawTree(path);
}

async function renderOntology() {
  const tree = await loadTree();
  const counts = {};
  tree.nodes.forEach((n) => { if (n.status) counts[n.status.kind] = (counts[n.status.kind] || 0) + 1; });
  $('#view').innerHTML = `
  <section class="wide"><h2>Class hierarchy (${tree.nodes.length} classes${S.action ? `, ${esc(S.action)} / ${esc(S.mode)}, τ ${tree.tau}` : ''})</h2>
    <p class="legend">${Object.keys(STATUS_TEXT).map((k) => `<span><span class="badge st-${k}">${STATUS_TEXT[k]}</span> ${counts[k] || 0}</span>`).join('')}</p>
    <input type="search" id="search" placeholder="Search classes (name, label or IRI)" aria-label="Search classes">
    <ul id="matches" class="muted"></ul>
    <p class="muted">Arrow keys move and open, Enter shows the object. A class with several parents appears under each.</p>
    <ul class="tree" id="tree" role="tree" aria-label="Classes"></ul></section>`;
  drawTree();
  const t = $('#tree');
  t.addEventListener('keydown', onTreeKey);
  t.addEventListener('click', (ev) => {
    const item = ev.target.closest('[role=treeitem]');
    if (!item) return;
    if (!ev.target.closest('.twisty')) { go('object', S.tree.nodes[Number(item.dataset.node)].name); return; }
    const path = item.dataset.path;
    if (S.expanded.has(path)) S.expanded.delete(path); else S.expanded.add(path);
    drawTree(path);
  });
  $('#search').addEventListener('input', (ev) => {
    const q = ev.target.value.trim().toLowerCase();
    const ul = $('#matches');
    if (!q) { ul.innerHTML = ''; return; }
    const hits = [];
    tree.nodes.forEach((n, i) => { if (hits.length < 20 && (n.name.toLowerCase().includes(q) || (n.label || '').toLowerCase().includes(q) || n.iri.toLowerCase().includes(q))) hits.push(i); });
    ul.innerHTML = hits.map((i) => `<li><a href="#" data-reveal="${i}">${esc(tree.nodes[i].name)}</a> ${statusBadge(tree.nodes[i].status)}</li>`).join('') || '<li>no class matches</li>';
    ul.querySelectorAll('[data-reveal]').forEach((a) => a.addEventListener('click', (e) => { e.preventDefault(); reveal(Number(a.dataset.reveal)); }));
  });
}

function why(o, detail, tau) {
  const name = o.object_class.name;
  if (o.own_model !== null) return `${name} has its own model (id ${o.own_model}); Algorithm 1 uses it directly.`;
  if (!o.best) {
    if (o.new_model_needed) return o.new_model_reason === 'empty_cluster'
      ? `No class near ${name} has a model (C_o is empty): a new model is needed.`
      : `Every candidate fails at least as often as τ ${tau}: a new model is needed.`;
    return `No candidate reaches τ ${tau} yet, so there is no o* for ${name}.`;
  }
  const c = o.candidates.find((x) => x.object_class.iri === o.best.iri);
  const parent = detail.parents[0];
  const rel = c.relation === 'sibling' && parent ? `sibling under ${parent.name}` : c.relation === 'ancestor' ? `an ancestor of ${name}` : c.relation === 'child' ? `a subclass of ${name}` : c.relation;
  return `${c.object_class.name}'s model: ${rel}, Wu-Palmer ${fmt(c.similarity, 2)}, ${c.successes} of ${c.successes + c.failures} successes, mean ${fmt(c.mean, 2)} ≥ τ ${tau}.`;
}

// The latest `n` items of a list, newest first: one request with
// `order=desc`; `more` says that older ones exist.
async function latestPage(path, filter, n = 100) {
  const page = await api(`${path}?${qs({ ...filter, limit: n, order: 'desc' })}`);
  return { items: page.items, more: Boolean(page.next_cursor) };
}

async function renderObject(route) {
  const name = route.arg;
  if (!name) {
    $('#view').innerHTML = '<section class="wide"><h2>Object</h2><p>Pick a class in the <a href="#/ontology">ontology</a>.</p><form id="pick"><input id="pick-name" placeholder="Class name, e.g. Orange" aria-label="Class"> <button>Show</button></form></section>';
    $('#pick').addEventListener('submit', (e) => { e.preventDefault(); go('object', $('#pick-name').value.trim()); });
    return;
  }
  if (!S.action) { $('#view').innerHTML = '<section class="wide"><p>No action is configured or in use yet.</p></section>'; return; }
  const filter = { action: S.action, mode: S.mode, object_class: name };
  const [detail, suit, sels, outs, every] = await Promise.all([
    api(`/v1/classes/${encodeURIComponent(name)}`),
    api(`/v1/suitability?${qs({ action: S.action, mode: S.mode, object_class: name })}`),
    latestPage('/v1/selections', filter),
    latestPage('/v1/outcomes', filter),
    api(`/v1/suitability/actions?${qs({ object_class: name })}`),
  ]);
  const o = suit.objects[0];
  const standing = (x) => x.own_model !== null ? 'own model' : x.best ? `generalised: ${x.best.name}` : x.new_model_needed ? 'needs a new model' : 'no o* yet';
  const cands = [...o.candidates].sort((x, y) => y.mean - x.mean);
  $('#view').innerHTML = `
  <section class="wide" id="object-view"><h2>${esc(detail.name)} <span class="muted">for ${esc(S.action)} / ${esc(S.mode)}, t = ${o.t}</span></h2>
    <p class="sentence" id="why">${esc(why(o, detail, suit.tau))}</p>
    <p class="muted">${esc(detail.iri)} · parents: ${detail.parents.map(classLink).join(', ') || '–'} · children: ${detail.children.map(classLink).join(', ') || '–'}</p></section>
  <section class="wide"><h2>C_o: candidates</h2><div class="scroll"><table id="candidates"><thead><tr><th>class</th><th>relation</th><th class="num">similarity</th><th class="num">successes</th><th class="num">failures</th><th class="num">mean</th><th class="num">90% interval</th><th class="num">P_t</th><th>model</th></tr></thead><tbody>
    ${cands.map((c) => `<tr${o.best && o.best.iri === c.object_class.iri ? ' class="best"' : ''}><td>${classLink(c.object_class)}${o.best && o.best.iri === c.object_class.iri ? ' <span class="badge st-generalised">o*</span>' : ''}</td><td>${esc(c.relation)}</td><td class="num">${fmt(c.similarity)}</td><td class="num">${c.successes}</td><td class="num">${c.failures}</td><td class="num">${fmt(c.mean)}</td><td class="num">[${fmt(c.interval[0])}, ${fmt(c.interval[1])}]</td><td class="num">${fmt(c.prior)}</td><td><a href="#/model/${c.model_id}">${c.model_id}</a></td></tr>`).join('') || '<tr><td colspan="9" class="muted">C_o is empty: no class near this one has a model.</td></tr>'}
    </tbody></table></div></section>
  ${cands.length ? `<section class="wide"><h2>Beta posterior of each candidate on ${esc(detail.name)}</h2>${densityPlot(cands.map((c) => ({ name: c.object_class.name, alpha: c.alpha, beta: c.beta })), suit.tau)}</section>` : ''}
  <section class="wide"><h2>${esc(detail.name)} for every action</h2><table id="every-action"><thead><tr><th>action</th><th>mode</th><th class="num">τ</th><th class="num">candidates</th><th>standing</th></tr></thead><tbody>
    ${every.map((x) => `<tr><td>${esc(x.action)}</td><td>${esc(x.mode)}</td><td class="num">${x.tau}</td><td class="num">${x.candidates.length}</td><td>${esc(standing(x))}</td></tr>`).join('') || '<tr><td colspan="5" class="muted">no action has models</td></tr>'}
    </tbody></table></section>
  <section><h2>Selections (${sels.more ? `latest ${sels.items.length}` : sels.items.length})</h2><div class="scroll"><table id="object-selections"><thead><tr><th>id</th><th>t</th><th>decision</th><th>model</th><th>robot</th><th>pending</th></tr></thead><tbody>
    ${sels.items.map((s) => `<tr><td>${s.selection_id}</td><td>${s.t}</td><td>${esc(s.decision)}</td><td>${classLink(s.model_class)}</td><td>${esc(s.robot_id || '–')}</td><td>${s.pending ? 'yes' : ''}</td></tr>`).join('') || '<tr><td colspan="6" class="muted">none</td></tr>'}
    </tbody></table></div></section>
  <section><h2>Outcomes (${outs.more ? `latest ${outs.items.length}` : outs.items.length})</h2><div class="scroll"><table id="object-outcomes"><thead><tr><th>id</th><th>model</th><th>outcome</th><th>robot</th><th>at</th></tr></thead><tbody>
    ${outs.items.map((x) => `<tr><td>${x.outcome_id}</td><td>${classLink(x.model_class)}</td><td>${outcomeCell(x.success)}</td><td>${esc(x.robot_id || '–')}</td><td>${esc(x.created_at)}</td></tr>`).join('') || '<tr><td colspan="5" class="muted">none</td></tr>'}
    </tbody></table></div></section>`;
}

async function renderModel(route) {
  if (!route.arg) {
    const models = await api(`/v1/models?${qs({ limit: 1000, action: S.action || undefined })}`);
    $('#view').innerHTML = `<section class="wide"><h2>Models${S.action ? ` for ${esc(S.action)}` : ''}</h2><ul>${models.items.map((m) => `<li><a href="#/model/${m.id}">${esc(m.name)}</a> (${esc(m.object_class.name)}, ${esc(m.mode)})</li>`).join('') || '<li class="muted">none</li>'}</ul></section>`;
    return;
  }
  const m = await api(`/v1/models/${encodeURIComponent(route.arg)}`);
  // model_id: this model's own record, not its class's current model's.
  const g = await api(`/v1/heuristics/generalisation?${qs({ action: m.action, mode: m.mode, model_class: m.object_class.iri, model_id: m.id })}`);
  const admin = S.role === 'admin';
  const refusal = !m.active ? 'the model is retired' : !g.meets_tau ? ({ siblings_below_tau: 'some siblings are below τ', no_siblings: 'the class has no siblings' }[g.reason] || g.reason) : '';
  $('#view').innerHTML = `
  <section class="wide" id="model-view"><h2>Model ${m.id}: ${esc(m.name)}</h2>
    <p>${esc(m.action)} / ${esc(m.mode)} for ${classLink(m.object_class)} · ${m.active ? 'active' : 'retired ' + esc(m.retired_at)} · created ${esc(m.created_at)}${m.promoted_from ? ` · promoted from <a href="#/model/${m.promoted_from}">${m.promoted_from}</a>` : ''}${m.lineage !== m.id ? ` · keeps the evidence of model <a href="#/model/${m.lineage}">${m.lineage}</a>'s lineage` : ''}</p>
    <p>Generalisation heuristic (τ ${g.tau}): <strong>${g.meets_tau ? 'every sibling meets τ: the model may move up to ' + g.parents.map((p) => esc(p.name)).join(', ') : esc(refusal)}</strong></p>
    ${admin ? `<p><button id="promote"${refusal ? ' disabled' : ''}>Promote to ${g.parents.map((p) => esc(p.name)).join(', ') || 'parent'}</button> <span id="promote-result" class="muted">${refusal ? 'Not allowed: ' + esc(refusal) + '.' : ''}</span></p>` : '<p class="muted">Promotion needs an admin token.</p>'}
  </section>
  <section class="wide"><h2>Siblings of ${esc(m.object_class.name)}</h2><div class="scroll"><table id="siblings"><thead><tr><th>sibling</th><th class="num">successes</th><th class="num">failures</th><th class="num">mean</th><th class="num">90% interval</th><th>≥ τ ${g.tau}</th></tr></thead><tbody>
    ${g.siblings.map((s) => `<tr><td>${classLink(s.object_class)}</td><td class="num">${s.successes}</td><td class="num">${s.failures}</td><td class="num">${fmt(s.mean)}</td><td class="num">[${fmt(s.interval[0])}, ${fmt(s.interval[1])}]</td><td>${s.meets_tau ? '<span class="ok">yes</span>' : '<span class="fail">no</span>'}</td></tr>`).join('') || '<tr><td colspan="6" class="muted">no siblings</td></tr>'}
    </tbody></table></div></section>`;
  const b = $('#promote');
  if (b) b.addEventListener('click', async () => {
    try {
      const p = await api(`/v1/models/${m.id}/promote`, { method: 'POST', body: {} });
      $('#promote-result').textContent = `Promoted: new model ${p.models.map((x) => x.id).join(', ')}.`;
    } catch (e) {
      if (!(e instanceof AuthNeeded)) $('#promote-result').textContent = `Refused: ${e.message}`;
    }
  });
}

// ---- live updates --------------------------------------------------------

async function drain(path, last, idOf) {
  const items = [];
  let cursor = cursorAfter(last);
  // Bounded: at most 10 pages per poll; the rest comes with the next one.
  for (let page = 0; page < 10; page++) {
    const fresh = {};
    const r = await api(`${path}${path.includes('?') ? '&' : '?'}${qs({ limit: 1000, cursor })}`, { fresh });
    // 304: the same answer as last time, whose items are already shown.
    if (!fresh.changed) break;
    items.push(...r.items);
    if (!r.next_cursor) break;
    cursor = r.next_cursor;
  }
  return { items, last: items.length ? idOf(items[items.length - 1]) : last };
}

async function latestId(path) {
  // The newest id: the first item of the list newest first.
  const page = await api(`${path}?${qs({ limit: 1, order: 'desc' })}`);
  return page.items.length ? page.items[0].selection_id : 0;
}

async function poll() {
  try {
    const [o, s] = await Promise.all([
      drain(`/v1/outcomes?${qs({ since: S.openedAt })}`, S.lastOutcome, (x) => x.outcome_id),
      drain('/v1/selections', S.lastSelection, (x) => x.selection_id),
    ]);
    S.lastOutcome = o.last;
    S.lastSelection = s.last;
    $('#live').classList.remove('off');
    const news = [
      ...s.items.map((x) => `selection ${x.selection_id}: ${esc(x.action)} ${classLink(x.object_class)} → ${classLink(x.model_class)} (${esc(x.decision)})${x.robot_id ? ' by ' + esc(x.robot_id) : ''}`),
      ...o.items.map((x) => `outcome ${x.outcome_id}: ${esc(x.action)} ${classLink(x.object_class)} with ${classLink(x.model_class)}: ${outcomeCell(x.success)}${x.robot_id ? ' by ' + esc(x.robot_id) : ''}`),
    ];
    if (news.length) {
      S.feed.unshift(...news.reverse());
      S.feed.length = Math.min(S.feed.length, 200);
      S.version = (S.version || 0) + 1;
      // Redraw the open view; the tree keeps its expanded rows.
      if (S.route.view === 'ontology') {
        const focus = document.activeElement?.dataset?.path;
        const q = $('#search')?.value;
        await loadTree();
        if (!q) { await renderOntology(); drawTree(focus); }
      } else if (S.route.view !== 'model') {
        await render();
      }
    }
  } catch (e) {
    $('#live').classList.add('off');
    if (e instanceof AuthNeeded) return;
  }
  setTimeout(poll, POLL_MS);
}

// ---- start ---------------------------------------------------------------

function setAction(a) {
  S.action = a;
  $('#action').value = a;
  S.tree = null;
}

async function start() {
  // Outcomes are polled from the time the page opened (a minute early, for
  // clock skew); selections have no time filter, so their last id is looked up.
  S.openedAt = new Date(Date.now() - 60000).toISOString();
  try {
    const session = await api('/v1/session');
    S.role = session.role;
    $('#live').classList.remove('off');
    $('#login').hidden = true;
    $('#view').hidden = false;
    $('#logout').hidden = !session.tokens_required;
    $('#role').textContent = session.tokens_required ? `token: ${session.role}` : 'no tokens configured';
    const [actions, models] = await Promise.all([api('/v1/actions'), api(`/v1/models?${qs({ limit: 1000 })}`)]);
    S.actions = [...new Set([...actions.items.map((x) => x.action), ...models.items.map((m) => m.action)])].sort();
    const sel = $('#action');
    sel.innerHTML = S.actions.map((a) => `<option>${esc(a)}</option>`).join('');
    if (S.actions.length) setAction(S.actions.includes(S.action) ? S.action : S.actions[0]);
    await render();
    S.lastSelection = await latestId('/v1/selections');
    setTimeout(poll, POLL_MS);
  } catch (e) {
    if (!(e instanceof AuthNeeded)) $('#view').innerHTML = `<section class="wide"><p class="error">${esc(e.message)}</p></section>`;
  }
}

$('#action').addEventListener('change', (e) => { setAction(e.target.value); render(); });
$('#mode').addEventListener('change', (e) => { S.mode = e.target.value.trim() || 'default'; S.tree = null; render(); });
window.addEventListener('hashchange', render);
start();
