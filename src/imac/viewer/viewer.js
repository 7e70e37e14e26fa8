// imac viewer: plain canvas 2-D, tiles of a level-of-detail pyramid built on demand.
// Layers arrive as one palette index per cell (north up), gzip + base64, decoded when first
// shown. The inspector computes a cell's chain from its counters with CellChain's formulas.
"use strict";
(function () {
  const t0 = performance.now();
  const meta = JSON.parse(document.getElementById("imac-meta").textContent);
  const W = meta.width, H = meta.height, RES = meta.resolution;
  const TILE = 256, UNKNOWN = 255, MAX_CELL_PX = 64, MAX_TILES = 512;
  const canvas = document.getElementById("map");
  const ctx = canvas.getContext("2d");
  const byName = new Map(meta.layers.map((l) => [l.name, l]));
  const decoded = new Map();   // layer name -> Uint8Array of indices
  const palettes = new Map();  // layer name -> Uint32Array RGBA (little-endian ABGR words)
  const tiles = new Map();     // "layer|level|tx|ty" -> canvas (insertion order = age)
  let cells = null;            // decoded cell state, when ready
  let current = null, scale = 1, ox = 0, oy = 0, pinned = null, hover = null;
  let drawQueued = false;

  function bytesOf(id) {
    const text = document.getElementById(id).textContent.trim();
    if (Uint8Array.fromBase64) return Uint8Array.fromBase64(text);
    const s = atob(text), u = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
    return u;
  }
  async function inflate(id) {
    const stream = new Blob([bytesOf(id)]).stream().pipeThrough(new DecompressionStream("gzip"));
    return await new Response(stream).arrayBuffer();
  }
  const TYPED = { float32: Float32Array, float64: Float64Array, uint32: Uint32Array,
                  int8: Int8Array, uint8: Uint8Array };

  function palette(name) {
    if (!palettes.has(name)) {
      const s = atob(byName.get(name).palette), rgb = new Uint8Array(s.length);
      for (let i = 0; i < s.length; i++) rgb[i] = s.charCodeAt(i);
      const p = new Uint32Array(256);
      for (let i = 0; i < 256; i++) {
        p[i] = (255 << 24 | rgb[3 * i + 2] << 16 | rgb[3 * i + 1] << 8 | rgb[3 * i]) >>> 0;
      }
      palettes.set(name, p);
    }
    return palettes.get(name);
  }
  function rgbOf(name, index) {
    const v = palette(name)[index];
    return `rgb(${v & 255},${(v >>> 8) & 255},${(v >>> 16) & 255})`;
  }

  // ------------------------------------------------------------------ tiles
  function levelFor(s) { return s >= 1 ? 0 : Math.max(0, Math.floor(Math.log2(1 / s) + 1e-9)); }
  function tile(name, level, tx, ty) {
    const key = `${name}|${level}|${tx}|${ty}`;
    let c = tiles.get(key);
    if (c) { tiles.delete(key); tiles.set(key, c); return c; }
    const step = 1 << level, span = TILE * step;
    const x0 = tx * span, y0 = ty * span;
    const tw = Math.min(TILE, Math.ceil((W - x0) / step));
    const th = Math.min(TILE, Math.ceil((H - y0) / step));
    c = document.createElement("canvas");
    c.width = tw; c.height = th;
    const img = new ImageData(tw, th);
    const out = new Uint32Array(img.data.buffer);
    const idx = decoded.get(name), pal = palette(name);
    for (let py = 0; py < th; py++) {
      const row = (y0 + py * step) * W + x0;
      for (let px = 0; px < tw; px++) out[py * tw + px] = pal[idx[row + px * step]];
    }
    c.getContext("2d").putImageData(img, 0, 0);
    tiles.set(key, c);
    while (tiles.size > MAX_TILES) tiles.delete(tiles.keys().next().value);
    return c;
  }
  function draw() {
    drawQueued = false;
    const dpr = window.devicePixelRatio || 1;
    const cw = canvas.clientWidth, ch = canvas.clientHeight;
    if (canvas.width !== Math.round(cw * dpr) || canvas.height !== Math.round(ch * dpr)) {
      canvas.width = Math.round(cw * dpr); canvas.height = Math.round(ch * dpr);
    }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "#e8e8e8";
    ctx.fillRect(0, 0, cw, ch);
    if (!current || !decoded.has(current)) return;
    ctx.imageSmoothingEnabled = false;
    const level = levelFor(scale * dpr), step = 1 << level, span = TILE * step;
    const cx0 = Math.max(0, Math.floor(-ox / scale)), cy0 = Math.max(0, Math.floor(-oy / scale));
    const cx1 = Math.min(W, Math.ceil((cw - ox) / scale)), cy1 = Math.min(H, Math.ceil((ch - oy) / scale));
    for (let ty = Math.floor(cy0 / span); ty * span < cy1; ty++) {
      for (let tx = Math.floor(cx0 / span); tx * span < cx1; tx++) {
        const c = tile(current, level, tx, ty);
        ctx.drawImage(c, ox + tx * span * scale, oy + ty * span * scale,
                      c.width * step * scale, c.height * step * scale);
      }
    }
    ctx.strokeStyle = "#555"; ctx.lineWidth = 1;
    ctx.strokeRect(ox - 0.5, oy - 0.5, W * scale + 1, H * scale + 1);
    const mark = pinned || hover;
    if (mark && scale >= 3) {
      ctx.strokeStyle = pinned ? "#ff00ff" : "#00c0ff"; ctx.lineWidth = 2;
      ctx.strokeRect(ox + mark.ix * scale, oy + mark.iy * scale, scale, scale);
    }
  }
  function redraw() { if (!drawQueued) { drawQueued = true; requestAnimationFrame(draw); } }

  // ------------------------------------------------------------- view control
  function fit() {
    const cw = canvas.clientWidth, ch = canvas.clientHeight;
    // an empty map (no cells) has no scale to fit: one pixel per cell, centred
    scale = W > 0 && H > 0 ? Math.min(cw / W, ch / H) * 0.98 : 1;
    ox = (cw - W * scale) / 2; oy = (ch - H * scale) / 2;
    redraw();
  }
  function zoomAt(factor, sx, sy) {
    const minScale = W > 0 && H > 0 ? Math.min(canvas.clientWidth / W, canvas.clientHeight / H) / 8 : 1;
    const ns = Math.min(MAX_CELL_PX, Math.max(minScale, scale * factor));
    ox = sx - (sx - ox) * ns / scale; oy = sy - (sy - oy) * ns / scale; scale = ns;
    redraw();
  }
  function cellAt(sx, sy) {
    const ix = Math.floor((sx - ox) / scale), iy = Math.floor((sy - oy) / scale);
    return ix >= 0 && iy >= 0 && ix < W && iy < H ? { ix, iy } : null;
  }
  let drag = null;
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    const r = canvas.getBoundingClientRect();
    zoomAt(Math.exp(-e.deltaY * 0.0015), e.clientX - r.left, e.clientY - r.top);
  }, { passive: false });
  canvas.addEventListener("mousedown", (e) => { drag = { x: e.clientX, y: e.clientY, moved: false }; });
  window.addEventListener("mouseup", (e) => {
    if (drag && !drag.moved) {
      const r = canvas.getBoundingClientRect();
      const c = cellAt(e.clientX - r.left, e.clientY - r.top);
      if (c && e.target === canvas) {
        pinned = pinned && pinned.ix === c.ix && pinned.iy === c.iy ? null : c;
        inspect(pinned || c);
      }
    }
    drag = null;
  });
  window.addEventListener("mousemove", (e) => {
    const r = canvas.getBoundingClientRect();
    const sx = e.clientX - r.left, sy = e.clientY - r.top;
    if (drag) {
      const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
      if (Math.abs(dx) + Math.abs(dy) > 2) drag.moved = true;
      if (drag.moved) { ox += dx; oy += dy; drag.x = e.clientX; drag.y = e.clientY; redraw(); }
      return;
    }
    if (e.target !== canvas) return;
    hover = cellAt(sx, sy);
    const x = meta.origin[0] + (sx - ox) / scale * RES;
    const y = meta.origin[1] + (H - (sy - oy) / scale) * RES;
    document.getElementById("status").textContent =
      `x ${x.toFixed(3)} m, y ${y.toFixed(3)} m` + (hover ? `  [row ${H - 1 - hover.iy}, col ${hover.ix}]` : "");
    if (!pinned && hover) inspect(hover);
    redraw();
  });
  const centre = () => [canvas.clientWidth / 2, canvas.clientHeight / 2];
  document.getElementById("zoom-in").onclick = () => zoomAt(2, ...centre());
  document.getElementById("zoom-out").onclick = () => zoomAt(0.5, ...centre());
  document.getElementById("fit").onclick = fit;
  window.addEventListener("keydown", (e) => {
    if (e.key === "+" || e.key === "=") zoomAt(2, ...centre());
    else if (e.key === "-") zoomAt(0.5, ...centre());
    else if (e.key === "0") fit();
  });
  window.addEventListener("resize", redraw);

  // ------------------------------------------------------------------ layers
  async function setLayer(name) {
    if (!byName.has(name)) throw new Error(`no layer ${name}`);
    if (!decoded.has(name)) decoded.set(name, new Uint8Array(await inflate(byName.get(name).blob)));
    current = name;
    const radio = document.querySelector(`#layers input[value="${name}"]`);
    if (radio) radio.checked = true;
    legend(name);
    document.body.dataset.layer = name;
    redraw();
    await new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
  }
  function legend(name) {
    const l = byName.get(name), box = document.getElementById("legend");
    document.getElementById("legend-name").textContent = name;
    box.innerHTML = "";
    const row = (index, label, count) => {
      const d = document.createElement("div");
      d.className = "item";
      d.innerHTML = `<span class="sw" style="background:${rgbOf(name, index)}"></span>` +
        `<span class="label"></span><span class="count" style="margin-left:auto"></span>`;
      d.querySelector(".label").textContent = label;
      d.querySelector(".count").textContent = count === undefined ? "" : count.toLocaleString("en");
      if (count !== undefined) d.dataset.count = count;
      d.dataset.label = label;
      box.appendChild(d);
    };
    if (l.legend.type === "categories") {
      for (const it of l.legend.items) row(it.index, it.label, it.count);
      return;
    }
    const g = l.legend, bar = document.createElement("canvas");
    bar.width = 254; bar.height = 1;
    const bctx = bar.getContext("2d"), img = bctx.createImageData(254, 1);
    const pal = palette(name), o = new Uint32Array(img.data.buffer);
    for (let i = 0; i < 254; i++) o[i] = pal[i];
    bctx.putImageData(img, 0, 0);
    box.appendChild(bar);
    const ticks = document.createElement("div");
    ticks.id = "ticks";
    const vals = g.log ? [] : [g.min, (g.min + g.max) / 2, g.max];
    if (g.log) {
      for (let e = Math.log10(g.min); e <= Math.log10(g.max) + 1e-9; e++) vals.push(10 ** e);
    }
    ticks.innerHTML = vals.map((v) => `<span>${g.log ? v.toExponential(0) : +v.toFixed(2)}</span>`).join("");
    box.appendChild(ticks);
    const unit = document.createElement("div");
    unit.textContent = g.unit;
    box.appendChild(unit);
    row(UNKNOWN, g.unknown, g.unknown_count);
  }

  // --------------------------------------------------------------- inspector
  function rpow(r, n) { const m = Math.abs(r) ** n; return r < 0 && n % 2 === 1 ? -m : m; }
  function chain(ix, iy) {
    const k = iy * W + ix, c = cells;
    const ae = c.alpha_entry[k], be = c.beta_entry[k], ax = c.alpha_exit[k], bx = c.beta_exit[k];
    const le = ae / be, lx = ax / bx, s = le + lx;
    const last = c.last_state[k], code = c.classes[k];
    const r = 1.0 - le - lx;
    const piOcc = le / s;
    // steps_to_converge: ceil(ln(eps s / le) / ln|r|), 0 when already within eps
    const eps = meta.converge_eps, d0 = le / s, ar = Math.abs(r);
    let steps = Math.ceil(Math.log(eps / d0) / Math.log(ar));
    if (ar === 0) steps = 1;
    if (ar >= 1) steps = Infinity;
    if (d0 <= eps) steps = 0;
    steps = Math.max(steps, 0);
    const uOcc = last === 1 ? 1.0 : 0.0, series = [];
    for (let n = 0; n <= meta.predict_scans; n++) series.push(piOcc + (uOcc - piOcc) * rpow(r, n));
    const row = H - 1 - iy;
    return {
      row, col: ix, i: meta.origin_cell[0] + ix, j: meta.origin_cell[1] + row,
      x: meta.origin[0] + (ix + 0.5) * RES, y: meta.origin[1] + (row + 0.5) * RES,
      observations: c.observations[k], observations_free: be - 1.0, observations_occupied: bx - 1.0,
      alpha_entry: ae, beta_entry: be, alpha_exit: ax, beta_exit: bx,
      lambda_entry: le, lambda_exit: lx, last_state: last, class_code: code,
      class_name: meta.class_names[String(code)], stationary_occupied: piOcc,
      steps_to_converge: steps, predict: series,
    };
  }
  const LABELS = [
    ["x", "x (m, cell centre)"], ["y", "y (m, cell centre)"], ["row", "row"], ["col", "col"],
    ["i", "lattice i"], ["j", "lattice j"], ["observations", "observations"],
    ["observations_free", "seen free (beta_entry - 1)"],
    ["observations_occupied", "seen occupied (beta_exit - 1)"],
    ["alpha_entry", "alpha_entry"], ["beta_entry", "beta_entry"],
    ["alpha_exit", "alpha_exit"], ["beta_exit", "beta_exit"],
    ["lambda_entry", "lambda_entry (/scan)"], ["lambda_exit", "lambda_exit (/scan)"],
    ["class_name", "class"], ["last_state", "last state"],
    ["stationary_occupied", "stationary P(occ)"], ["steps_to_converge", "mixing time (scans, eps 0.01)"],
  ];
  function fmt(v) {
    if (typeof v === "string") return v;
    if (!Number.isFinite(v)) return String(v);
    if (Number.isInteger(v) && Math.abs(v) < 1e9) return v.toLocaleString("en");
    return Math.abs(v) >= 1e-3 && Math.abs(v) < 1e5 ? v.toFixed(4) : v.toExponential(3);
  }
  function inspect(c) {
    const box = document.getElementById("inspector");
    document.getElementById("pin-state").textContent = pinned ? "(pinned)" : "";
    if (!cells) { box.textContent = "loading cell data…"; return null; }
    const ch = chain(c.ix, c.iy);
    const layerVal = decoded.get(current)[c.iy * W + c.ix];
    const never = ch.observations === 0, below = ch.observations < meta.min_observations;
    box.dataset.evidence = never ? "never_observed" : below ? "below_gate" : "gated";
    let html = never
      ? `<div id="evidence" class="warn">never observed: no chain (the rates are the prior, not evidence)</div>`
      : below ? `<div id="evidence" class="warn">below the evidence gate: ${ch.observations} of ` +
        `${meta.min_observations} observations; rates and class are not trusted yet</div>` : "";
    html += "<table>";
    const keys = never ? new Set(["x", "y", "row", "col", "i", "j", "observations"]) : null;
    for (const [key, label] of LABELS) {
      if (keys && !keys.has(key)) continue;
      html += `<tr data-key="${key}"><th>${label}</th><td data-value="${ch[key]}">${fmt(ch[key])}</td></tr>`;
    }
    html += `<tr data-key="layer_index"><th>${current} colour</th><td data-value="${layerVal}">` +
      `<span class="sw" style="display:inline-block;background:${rgbOf(current, layerVal)}"></span></td></tr>`;
    html += "</table>";
    if (!never) {
      html += `<div>P(occupied) over the next ${meta.predict_scans} scans, from the last state</div>`;
      html += `<canvas id="predict" width="270" height="90"></canvas>`;
      html += `<div id="predict-range" style="font-size:11px;color:#555"></div>`;
    }
    box.innerHTML = html;
    box.dataset.row = ch.row; box.dataset.col = ch.col;
    box.dataset.predict = JSON.stringify(never ? [] : ch.predict);
    if (!never) plot(ch.predict, ch.stationary_occupied);
    return ch;
  }
  function plot(series, pi) {
    const c = document.getElementById("predict"), g = c.getContext("2d");
    const w = c.width, h = c.height, n = series.length - 1, pad = 4;
    g.clearRect(0, 0, w, h);
    const X = (i) => pad + (w - 2 * pad) * i / Math.max(n, 1), Y = (p) => h - pad - (h - 2 * pad) * p;
    g.strokeStyle = "#ccc"; g.setLineDash([3, 3]);
    for (const p of [0, 0.5, 1]) { g.beginPath(); g.moveTo(pad, Y(p)); g.lineTo(w - pad, Y(p)); g.stroke(); }
    g.strokeStyle = "#e08000"; g.beginPath(); g.moveTo(pad, Y(pi)); g.lineTo(w - pad, Y(pi)); g.stroke();
    g.setLineDash([]); g.strokeStyle = "#1060c0"; g.lineWidth = 1.5; g.beginPath();
    series.forEach((p, i) => (i ? g.lineTo(X(i), Y(p)) : g.moveTo(X(i), Y(p))));
    g.stroke();
    document.getElementById("predict-range").textContent =
      `blue: P(occ) after n = 0..${n} scans; orange: stationary ${pi.toFixed(4)}; grid 0, 0.5, 1`;
  }

  // -------------------------------------------------------------------- setup
  document.getElementById("title").textContent = meta.title;
  document.getElementById("summary").textContent =
    `${W.toLocaleString("en")} x ${H.toLocaleString("en")} cells at ${RES} m, ` +
    `${meta.n_scans.toLocaleString("en")} scans; evidence gate ${meta.min_observations} observations`;
  const list = document.getElementById("layers");
  for (const l of meta.layers) {
    const lab = document.createElement("label");
    const inp = document.createElement("input");
    inp.type = "radio"; inp.name = "layer"; inp.value = l.name;
    inp.addEventListener("change", () => setLayer(l.name));
    lab.appendChild(inp); lab.appendChild(document.createTextNode(" " + l.name));
    lab.dataset.layer = l.name;
    if (l.description) lab.title = l.description;
    list.appendChild(lab);
  }
  async function loadCells() {
    const out = {};
    for (const [k, spec] of Object.entries(meta.cells)) {
      out[k] = new TYPED[spec.dtype](await inflate(spec.blob));
    }
    cells = out;
    document.body.dataset.cellsReady = "1";
    if (pinned || hover) inspect(pinned || hover);
  }
  window.imacViewer = {
    meta, setLayer, fit,
    layer: () => current,
    // client (page) coordinates of the centre of cell [row, col] (row 0 = south)
    cellToClient(row, col) {
      const r = canvas.getBoundingClientRect();
      return [r.left + ox + (col + 0.5) * scale, r.top + oy + (H - 1 - row + 0.5) * scale];
    },
    zoomToCell(row, col, px) {
      scale = px; const cw = canvas.clientWidth, ch = canvas.clientHeight;
      ox = cw / 2 - (col + 0.5) * scale; oy = ch / 2 - (H - 1 - row + 0.5) * scale; redraw();
    },
    view: () => ({ scale, ox, oy, level: levelFor(scale * (window.devicePixelRatio || 1)) }),
    chain: (row, col) => (cells ? chain(col, H - 1 - row) : null),
  };
  (async () => {
    fit();
    if (meta.default_layer) await setLayer(meta.default_layer);
    draw();
    // since navigation start (parsing the page included), and since this script started
    document.body.dataset.loadMs = performance.now().toFixed(0);
    document.body.dataset.scriptMs = (performance.now() - t0).toFixed(0);
    document.body.dataset.ready = "1";
    await loadCells();
  })().catch((e) => {
    document.getElementById("status").textContent = "error: " + e;
    document.body.dataset.error = String(e);
  });
})();
