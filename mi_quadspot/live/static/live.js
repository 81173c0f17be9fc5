// quadspot live: the page. Everything arrives by WebSocket push (/ws); the image is fetched once per
// pushed frame, and only after the previous one loaded (never more than one request in flight).
'use strict';
(function () {
  const $ = (id) => document.getElementById(id);
  const img = $('frame'), exposure = $('exposure');
  let latest = 0, shown = '', loading = false, socket = null, retry = 500;
  const key = () => latest + '@' + exposure.value;  // what the image shows: the frame at an exposure

  function text(id, value, digits) {
    $(id).textContent = value === null || value === undefined ? '-' :
      (digits === undefined ? String(value) : Number(value).toFixed(digits));
  }

  function loadImage() {
    if (loading || latest === 0 || key() === shown) return;
    loading = true;
    const wanted = key();
    img.onload = img.onerror = () => { loading = false; shown = wanted; loadImage(); };
    img.src = '/frame.png?frame=' + latest + '&exposure=' + encodeURIComponent(exposure.value);
  }

  function srgb(c) {  // linear 0-1 to an 8-bit sRGB channel (IEC 61966-2-1)
    const x = Math.min(Math.max(c, 0), 1);
    return Math.round(255 * (x <= 0.0031308 ? 12.92 * x : 1.055 * Math.pow(x, 1 / 2.4) - 0.055));
  }

  function fixtures(rows) {
    const body = document.querySelector('#fixtures tbody');
    while (body.rows.length > rows.length) body.deleteRow(-1);
    rows.forEach((f, i) => {
      const row = body.rows[i] || body.insertRow();
      while (row.cells.length < 7) row.insertCell();
      const peak = Math.max(...f.rgb, 1e-9);
      const colour = 'rgb(' + f.rgb.map((c) => srgb(c / peak)).join(',') + ')';
      row.dataset.name = f.name;
      row.cells[0].textContent = f.name;
      row.cells[1].textContent = f.dimmer.toFixed(3);
      row.cells[1].className = 'dimmer';
      row.cells[2].innerHTML = '';
      const swatch = document.createElement('span');
      swatch.className = 'swatch';
      swatch.style.background = colour;
      swatch.title = f.rgb.map((c) => c.toFixed(3)).join(', ');
      row.cells[2].appendChild(swatch);
      row.cells[3].textContent = f.pan.toFixed(1) + '\u00b0';
      row.cells[4].textContent = f.tilt.toFixed(1) + '\u00b0';
      row.cells[5].textContent = f.zoom.toFixed(1) + '\u00b0';
      row.cells[6].textContent = f.gobo === null ? 'open' : f.gobo;
    });
  }

  function update(state) {
    $('error').hidden = !state.error;
    $('error').textContent = state.error || '';
    if (state.frame === undefined) return;
    text('frame-number', state.frame);
    text('spp', state.preview ? state.spp + ' (preview)' : state.spp);
    text('fps', state.fps, 1);
    text('samples', state.samples_per_s === null ? null : (state.samples_per_s / 1e6).toFixed(2) + ' M');
    text('latency', state.latency_ms, 0);
    text('dmx-frames', state.dmx_frames);
    text('dropped', state.dropped_packets);
    text('recompiles', state.recompiles);
    $('source').textContent = state.source;
    if (document.activeElement !== exposure && Number(exposure.value) !== state.exposure) {
      exposure.value = state.exposure;
      $('exposure-value').textContent = state.exposure;
    }
    fixtures(state.fixtures || []);
    if (state.frame > 0) { latest = state.frame; loadImage(); }
  }

  function connect() {
    socket = new WebSocket((location.protocol === 'https:' ? 'wss://' : 'ws://') + location.host + '/ws');
    socket.onopen = () => { retry = 500; $('connection').textContent = 'live'; $('connection').className = 'on'; };
    socket.onmessage = (event) => update(JSON.parse(event.data));
    socket.onclose = () => {  // the server stopped or restarted: reconnect, backing off to 10 s
      $('connection').textContent = 'disconnected'; $('connection').className = 'off';
      setTimeout(connect, retry); retry = Math.min(2 * retry, 10000);
    };
  }

  exposure.addEventListener('input', () => {
    $('exposure-value').textContent = exposure.value;
    if (socket && socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify({exposure: Number(exposure.value)}));
    loadImage();
  });
  connect();
})();
