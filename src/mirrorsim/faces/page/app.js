// The page of `mirrorsim serve`: one websocket, one session (see mirrorsim/faces/server.py).
"use strict";
const SVG = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);
const state = { scene: null, labels: [], pending: false, nextId: 1, voice: false };
const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");

function el(tag, attrs, parent) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

function log(who, text, cls) {
  const p = document.createElement("div");
  p.className = cls || who;
  p.textContent = (who === "person" ? "you: " : who === "robot" ? "robot: " : "") + text;
  $("log").appendChild(p);
  $("log").scrollTop = $("log").scrollHeight;
}

function drawScene(scene) {
  const svg = $("overlay");
  svg.setAttribute("viewBox", `0 0 ${scene.width} ${scene.height}`);
  svg.innerHTML = "";
  const defs = el("defs", {}, svg);
  const m = el("marker", { id: "arrow", viewBox: "0 0 10 10", refX: "8", refY: "5", markerWidth: "6", markerHeight: "6", orient: "auto-start-reverse" }, defs);
  el("path", { d: "M 0 0 L 10 5 L 0 10 z", fill: "#d0108a" }, m);
  for (const o of scene.objects) {
    const pts = o.outline || [[o.bbox[0], o.bbox[1]], [o.bbox[2], o.bbox[1]], [o.bbox[2], o.bbox[3]], [o.bbox[0], o.bbox[3]]];
    el("polygon", { class: "outline", id: `obj-${o.index}`, points: pts.map((p) => p.join(",")).join(" ") }, svg);
    const t = el("text", { class: "label", x: o.bbox[0], y: Math.max(12, o.bbox[1] - 4) }, svg);
    t.textContent = `${o.index}: ${o.name.replace(/^the /, "")}`;
  }
  el("g", { id: "pointing" }, svg);
}

function objectAt(xy) {
  let best = null, dist = Infinity;
  for (const o of state.scene.objects) {
    const d = Math.hypot(o.centroid[0] - xy[0], o.centroid[1] - xy[1]);
    if (d < dist) { dist = d; best = o; }
  }
  return best;
}

function point(targets, kind) {
  // the robot's arm comes in at the bottom centre of the image and points at each target
  const g = $("pointing");
  g.innerHTML = "";
  for (const o of state.scene.objects) $(`obj-${o.index}`).setAttribute("class", "outline");
  const from = [state.scene.width / 2, state.scene.height - 4];
  for (const xy of targets) {
    el("line", { class: "pointing", x1: from[0], y1: from[1], x2: xy[0], y2: xy[1] }, g);
    const o = objectAt(xy);
    if (o) $(`obj-${o.index}`).setAttribute("class", "outline " + kind);
  }
}

function drawLexicon(items) {
  const ul = $("lexicon");
  ul.innerHTML = "";
  for (const it of items) {
    const li = document.createElement("li");
    li.dataset.word = it.word;
    if (it.swatch) {
      const s = document.createElement("span");
      s.className = "swatch";
      s.style.background = it.swatch;
      li.appendChild(s);
    } else if (it.outline) {
      const svg = el("svg", { width: "26", height: "26", viewBox: "-1.2 -1.2 2.4 2.4", class: "shape" });
      el("polygon", { points: it.outline.map((p) => p.join(",")).join(" "), fill: "#ccc", stroke: "#333", "stroke-width": "0.12" }, svg);
      li.appendChild(svg);
    } else if (it.area !== undefined) {
      const svg = el("svg", { width: "26", height: "26", viewBox: "0 0 26 26" });
      el("circle", { cx: "13", cy: "13", r: String(Math.min(12, 2 + 60 * Math.sqrt(it.area))), fill: "#ccc", stroke: "#333" }, svg);
      li.appendChild(svg);
    }
    const w = document.createElement("b");
    w.textContent = it.word;
    const c = document.createElement("span");
    c.className = "channel";
    c.textContent = it.channel;
    li.append(w, c);
    ul.appendChild(li);
  }
}

function drawBars(labels) {
  const bars = $("bars");
  bars.innerHTML = "";
  for (const lab of labels) {
    const row = document.createElement("div");
    row.className = "bar-row";
    row.dataset.label = lab;
    row.innerHTML = `<span></span><div class="bar"><div></div></div><span class="p">0.00</span>`;
    row.firstChild.textContent = lab;
    bars.appendChild(row);
  }
}

function showFrame(f) {
  for (const row of $("bars").children) {
    const p = f.posterior[row.dataset.label] || 0;
    row.querySelector(".bar > div").style.width = (100 * p).toFixed(1) + "%";
    row.querySelector(".p").textContent = p.toFixed(2);
    row.classList.toggle("won", !!(f.decision && f.decision.label === row.dataset.label));
  }
  const d = f.decision, g = f.goal_decision;
  const parts = [`t = ${f.t.toFixed(2)} s`];
  if (d) parts.push(`decision: ${d.label} at ${d.t.toFixed(2)} s`);
  if (g) parts.push(`goal: ${g.label} at ${g.t.toFixed(2)} s`);
  if (!d && !g) parts.push("no decision yet");
  $("decision").textContent = parts.join(" | ");
}

function setPending(p) {
  state.pending = p;
  $("yes").disabled = !p;
  $("no").disabled = !p;
}

function send(msg) {
  msg.id = state.nextId++;
  ws.send(JSON.stringify(msg));
}

ws.onopen = () => { $("status").textContent = "connected"; };
ws.onclose = () => { $("status").textContent = "disconnected"; };
ws.onmessage = (ev) => {
  const m = JSON.parse(ev.data);
  if (m.type === "welcome") {
    state.scene = m.scene;
    state.labels = m.labels;
    $("status").textContent = `session ${m.session}`;
    $("source").textContent = m.source;
    drawScene(m.scene);
    drawLexicon(m.lexicon);
    drawBars(m.labels);
    log("robot", `I see ${m.scene.objects.length} objects. Tell me to point at or grasp one.`);
  } else if (m.type === "replies") {
    if (m.heard !== undefined) log("person", m.heard ? `(heard) ${m.heard}` : "(heard nothing)");
    for (const r of m.replies) {
      if (r.audio && state.voice) new Audio("data:audio/wav;base64," + r.audio).play().catch(() => {});
      if (r.ask) {
        const pts = Array.isArray(r.points_at[0]) ? r.points_at : [r.points_at];
        point(pts, "asked");
        log("robot", r.ask);
      } else if (r.act) {
        point([r.target], "acted");
        const o = objectAt(r.target);
        log("robot", `I ${r.act} ${o ? o.name : "it"}.`);
      } else if (r.error) {
        log("", r.error, "error");
      } else if (r.say) {
        log("robot", r.say);
      }
    }
    setPending(m.pending);
  } else if (m.type === "voice") {
    state.voice = m.on;
    $("voice").checked = m.on;
    if (!m.can_speak) log("", "this server cannot speak (no espeak-ng)", "error");
  } else if (m.type === "frame") {
    showFrame(m);
  } else if (m.type === "played") {
    $("play").disabled = false;
  } else if (m.type === "error") {
    log("", "protocol error: " + m.error, "error");
  }
};

$("command-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const text = $("command").value.trim();
  if (!text) return;
  log("person", text);
  send({ type: "say", text });
  $("command").value = "";
});
for (const a of ["yes", "no"]) {
  $(a).addEventListener("click", () => { log("person", a); send({ type: "answer", answer: a }); });
}
$("play").addEventListener("click", () => { $("play").disabled = true; send({ type: "play", speed: 1 }); });

$("voice").addEventListener("change", () => send({ type: "voice", on: $("voice").checked }));

// Hold to talk: record the microphone, resample to 16 kHz mono 16-bit WAV, send it to be heard.
function wavBase64(samples, rate) {
  const buf = new ArrayBuffer(44 + 2 * samples.length);
  const v = new DataView(buf);
  const str = (o, s) => { for (let i = 0; i < s.length; i++) v.setUint8(o + i, s.charCodeAt(i)); };
  str(0, "RIFF"); v.setUint32(4, 36 + 2 * samples.length, true); str(8, "WAVEfmt ");
  v.setUint32(16, 16, true); v.setUint16(20, 1, true); v.setUint16(22, 1, true);
  v.setUint32(24, rate, true); v.setUint32(28, 2 * rate, true); v.setUint16(32, 2, true);
  v.setUint16(34, 16, true); str(36, "data"); v.setUint32(40, 2 * samples.length, true);
  for (let i = 0; i < samples.length; i++) {
    const x = Math.max(-1, Math.min(1, samples[i]));
    v.setInt16(44 + 2 * i, x < 0 ? x * 32768 : x * 32767, true);
  }
  let bin = "";
  const bytes = new Uint8Array(buf);
  for (let i = 0; i < bytes.length; i += 8192) bin += String.fromCharCode.apply(null, bytes.subarray(i, i + 8192));
  return btoa(bin);
}

async function startTalking() {
  if (state.recorder) return;
  const stream = await navigator.mediaDevices.getUserMedia({ audio: true });
  const chunks = [];
  const rec = new MediaRecorder(stream);
  rec.ondataavailable = (e) => chunks.push(e.data);
  rec.onstop = async () => {
    stream.getTracks().forEach((t) => t.stop());
    const data = await new Blob(chunks).arrayBuffer();
    const decoded = await new AudioContext().decodeAudioData(data);
    const n = Math.ceil(decoded.duration * 16000);
    const off = new OfflineAudioContext(1, n, 16000);
    const src = off.createBufferSource();
    src.buffer = decoded;
    src.connect(off.destination);
    src.start();
    const out = await off.startRendering();
    send({ type: "hear", wav: wavBase64(out.getChannelData(0), 16000) });
  };
  rec.start();
  state.recorder = rec;
  $("talk").textContent = "Listening...";
}

function stopTalking() {
  if (!state.recorder) return;
  state.recorder.stop();
  state.recorder = null;
  $("talk").textContent = "Hold to talk";
}

$("talk").addEventListener("mousedown", () => startTalking().catch((e) => log("", "no microphone: " + e, "error")));
$("talk").addEventListener("mouseup", stopTalking);
$("talk").addEventListener("mouseleave", stopTalking);
