// The browser half of the ground station's web interface (groundstation/ui/app.py).
// The server sends one frame per display tick (gs.apply); this file moves the three.js
// objects NiceGUI created, points the cameras of the two rendered camera views (the preview
// and the programme monitor), draws the overlay, the programme's label, tally and cut
// buttons, the monitor's crew table and rolling plots, and keeps window.gs.state: what the
// page last applied (read by tests).
window.gs = window.gs || {};
(function (gs) {
  gs.ids = null;
  gs.state = {
    applied: 0,         // frames applied
    applyTimes: [],     // performance.now() of the last 200 frames
    frame: null,        // the last frame applied
    projected: {},      // actor -> [x, y] screen units, from the preview's own three.js camera
    lastReply: null,    // the interpreter's last reply {ok, message, warnings, line, at}
    lastReplyAt: 0,     // its r.at: ms since the epoch (Date.now), the same on a rebuilt page
    previewCamera: null,   // the preview's three.js camera as pointed (null: no camera to render)
    programmeCamera: null, // the programme monitor's (null while nothing is on air)
    errors: [],
  };
  const PLOT_SPAN = 30.0; // s of history in the rolling plots
  const series = {};       // key -> [[t, v...], ...]
  let seriesDrone = null;

  gs.init = function (ids) {
    gs.ids = ids;
  };

  function comp(which) {
    return gs.ids ? getElement(gs.ids[which]) : null;
  }

  function mesh(which, kind, name) {
    const c = comp(which);
    if (!c || !c.objects) return null;
    const id = ((gs.ids.objects[which] || {})[kind] || {})[name];
    const o = id && c.objects.get(id);
    return o && o.mesh && !o.ready_promise ? o.mesh : null;
  }

  function placeDrone(m, d) {
    m.position.set(d.position[0], d.position[1], d.position[2]);
    // FLU body, aviation angles: roll right-down positive, pitch nose-up positive
    m.rotation.set(d.roll || 0, -(d.pitch || 0), d.yaw || 0, "ZYX");
  }

  // The rendered camera views: which drone's camera each shows (its own airframe is hidden:
  // not in its image), the camera to render from (view.py preview_camera) and its overlay.
  const CAMERA_VIEWS = {
    preview: (f) => ({ drone: f.selected, camera: f.preview, overlay: "gs-overlay" }),
    programme: (f) => ({ drone: f.programme.on_air, camera: f.programme.camera, overlay: null }),
  };
  const VIEWS = [...Object.keys(CAMERA_VIEWS), "overview"];

  function lockCamera(c) {
    if (c.gsLocked || !c.controls) return;
    c.controls.enabled = false;
    c.controls.update = function () {};
    c.gsLocked = true;
  }

  // Point a camera view's three.js camera as ``p`` says (view.py preview_camera), its
  // height following the lens' aspect; returns what the camera now is.
  function pointCamera(c, p, overlay) {
    const cam = c.camera;
    if (Math.abs(cam.fov - p.vfov_deg) > 1e-9) {
      cam.fov = p.vfov_deg;
    }
    const w = c.$el.clientWidth;
    const h = Math.round(w / p.aspect);
    if (Math.abs(c.$el.clientHeight - h) > 1) {
      c.$el.style.height = h + "px";
      c.resize();
      const ov = overlay && document.getElementById(overlay);
      if (ov) ov.height = h;
    }
    if (c.camera_tween) c.camera_tween.stop();
    cam.position.set(p.position[0], p.position[1], p.position[2]);
    cam.up.set(p.up[0], p.up[1], p.up[2]);
    cam.lookAt(p.look_at[0], p.look_at[1], p.look_at[2]);
    cam.updateProjectionMatrix();
    cam.updateMatrixWorld(true);
    return {
      position: cam.position.toArray(), fov: cam.fov, aspect: cam.aspect,
      width: c.$el.clientWidth, height: c.$el.clientHeight,
    };
  }

  function updateCameraViews(frame) {
    for (const [which, of] of Object.entries(CAMERA_VIEWS)) {
      const v = of(frame);
      for (const d of Object.keys(frame.drones)) {
        const m = mesh(which, "drone", d);
        if (m) m.visible = d !== v.drone;
      }
      const c = comp(which);
      if (c && c.camera && v.camera) lockCamera(c);
      gs.state[which + "Camera"] = c && c.camera && v.camera ? pointCamera(c, v.camera, v.overlay) : null;
    }
  }

  function projectActors(c, actors) {
    const cam = c.camera;
    const out = {};
    for (const [name, a] of Object.entries(actors)) {
      const v = cam.position.clone().set(a.position[0], a.position[1], a.position[2]);
      const inCam = v.clone().applyMatrix4(cam.matrixWorldInverse);
      if (inCam.z >= 0) { out[name] = null; continue; }  // behind the lens
      v.project(cam);
      out[name] = [v.x, v.y];
    }
    return out;
  }

  function drawOverlay(frame) {
    const cv = document.getElementById("gs-overlay");
    if (!cv) return;
    const ctx = cv.getContext("2d");
    const W = cv.width, H = cv.height;
    ctx.clearRect(0, 0, W, H);
    const px = (xy) => [(xy[0] + 1) * 0.5 * W, (1 - xy[1]) * 0.5 * H];
    ctx.strokeStyle = "rgba(255,255,255,0.25)";
    ctx.lineWidth = 1;
    for (const f of [1 / 3, 2 / 3]) {
      ctx.beginPath(); ctx.moveTo(f * W, 0); ctx.lineTo(f * W, H); ctx.stroke();
      ctx.beginPath(); ctx.moveTo(0, f * H); ctx.lineTo(W, f * H); ctx.stroke();
    }
    ctx.font = "12px sans-serif";
    for (const [name, xy] of Object.entries(frame.targets || {})) {
      const [x, y] = px(xy);
      ctx.strokeStyle = "#ff9800"; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.arc(x, y, 10, 0, 2 * Math.PI); ctx.stroke();
      ctx.beginPath(); ctx.moveTo(x - 16, y); ctx.lineTo(x + 16, y); ctx.moveTo(x, y - 16); ctx.lineTo(x, y + 16); ctx.stroke();
      ctx.fillStyle = "#ff9800"; ctx.fillText(name + " target", x + 12, y - 12);
      const seen = gs.state.projected[name];
      if (seen) {
        const [sx, sy] = px(seen);
        ctx.setLineDash([4, 3]); ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(sx, sy); ctx.stroke(); ctx.setLineDash([]);
      }
    }
    for (const [name, xy] of Object.entries(gs.state.projected)) {
      if (!xy) continue;
      const [x, y] = px(xy);
      ctx.fillStyle = "#00e5ff";
      ctx.beginPath(); ctx.arc(x, y, 4, 0, 2 * Math.PI); ctx.fill();
      ctx.fillText(name, x + 6, y + 14);
    }
  }

  function fmt(v, digits, unit) {
    if (v === null || v === undefined) return "-";
    if (typeof v === "boolean") return v ? "yes" : "no";
    if (typeof v === "number") return v.toFixed(digits) + (unit || "");
    return String(v);
  }

  function updateMonitor(frame) {
    const m = frame.monitor || {};
    const show = {
      drone: m.t === undefined ? "-" : frame.selected,
      mode: fmt(m.mode), armed: fmt(m.armed), safety: fmt(m.safety),
      battery: m.battery === null || m.battery === undefined ? "-" : (100 * m.battery).toFixed(0) + " %",
      distance_to_setpoint: fmt(m.distance_to_setpoint, 2, " m"),
      orientation: [m.yaw_deg, m.pitch_deg, m.roll_deg].map((a) => fmt(a, 1, "°")).join(" / "),
      framing_error: fmt(m.framing_error, 3), in_frame: fmt(m.in_frame),
      jitter_ms: fmt(m.jitter_ms, 2, " ms"), deadline_misses: fmt(m.deadline_misses, 0),
      shot: m.shot ? m.shot + (m.shot_progress === null || m.shot_progress === undefined ? "" : " (" + (100 * m.shot_progress).toFixed(0) + " %)") : "-",
      link: (m.link_ok ? "link ok" : "NO LINK") + ", " + (m.mocap_ok ? "mocap ok" : "NO MOCAP"),
      camera: fmt(m.camera), recording: fmt(m.recording),
      mavlink_dropped: Object.entries(m.mavlink_dropped || {}).filter(([, n]) => n).map(([k, n]) => k + " " + n).join(", ") || "none",
      natnet_rejected: Object.entries(m.natnet_rejected || {}).filter(([, n]) => n).map(([k, n]) => k + " " + n).join(", ") || "none",
    };
    for (const [k, v] of Object.entries(show)) {
      const el = document.getElementById("gs-m-" + k);
      if (el && el.textContent !== v) el.textContent = v;
    }
    if (seriesDrone !== frame.selected) {
      for (const k of Object.keys(series)) delete series[k];
      seriesDrone = frame.selected;
    }
    if (m.t === undefined) return;
    const push = (k, vals) => {
      const s = (series[k] = series[k] || []);
      if (s.length && s[s.length - 1][0] >= m.t) return;
      s.push([m.t, ...vals]);
      while (s.length && s[0][0] < m.t - PLOT_SPAN) s.shift();
    };
    push("distance_to_setpoint", [m.distance_to_setpoint]);
    push("battery", [m.battery === null || m.battery === undefined ? null : 100 * m.battery]);
    push("orientation", [m.yaw_deg, m.pitch_deg, m.roll_deg]);
    push("framing_error", [m.framing_error]);
    push("jitter_ms", [m.jitter_ms]);
    for (const k of Object.keys(series)) drawPlot(k, m.t);
  }

  // The programme monitor: its label and tally (view.py programme_view), black while nothing
  // is on air, and a cut button per crew row (the one on air lit), in the crew's order. A
  // button's click goes to the server through the buttons' box's own handler.
  const cutButtons = {};  // drone -> <button>
  function updateProgramme(frame) {
    const p = frame.programme;
    const label = document.getElementById("gs-programme-label");
    if (label && label.textContent !== p.label) label.textContent = p.label;
    const pic = document.querySelector('[data-gs="programme-picture"]');
    if (pic) pic.classList.toggle("gs-on-air", !!p.on_air);
    const c = comp("programme");
    if (c && c.$el) c.$el.style.visibility = p.camera ? "visible" : "hidden";
    const box = document.getElementById("gs-cuts");
    if (!box) return;
    const seen = new Set();
    (frame.crew || []).forEach((r, i) => {
      seen.add(r.drone);
      let b = cutButtons[r.drone];
      if (!b || !b.isConnected) {
        b = document.createElement("button");
        b.className = "gs-cut";
        b.dataset.gs = "cut-" + r.drone;
        b.dataset.cut = r.drone;
        b.textContent = r.drone;
        b.title = "cut to " + r.drone;
        cutButtons[r.drone] = b;
      }
      if (box.children[i] !== b) box.insertBefore(b, box.children[i] || null);
      b.classList.toggle("gs-on-air", !!r.on_air);
      b.setAttribute("aria-pressed", r.on_air ? "true" : "false");
    });
    for (const [d, b] of Object.entries(cutButtons)) {
      if (!seen.has(d)) { b.remove(); delete cutButtons[d]; }
    }
  }

  // The crew table: one row per drone, its texts made by the server (view.py crew_row);
  // here only drawn. A row's click goes to the server through the table's own handler.
  const crewRows = {};  // drone -> <tr>
  function updateCrew(frame) {
    const body = document.getElementById("gs-crew-body");
    if (!body) return;
    const rows = frame.crew || [];
    const seen = new Set();
    rows.forEach((r, i) => {
      seen.add(r.drone);
      let tr = crewRows[r.drone];
      if (!tr || !tr.isConnected) {
        tr = document.createElement("tr");
        tr.dataset.gs = "crew-" + r.drone;
        tr.dataset.drone = r.drone;
        for (let k = 0; k < r.cells.length; k++) {
          const td = document.createElement("td");
          td.dataset.col = gs.ids.crew_columns[k];  // the column's key (view.py CREW_COLUMNS)
          tr.appendChild(td);
        }
        crewRows[r.drone] = tr;
      }
      if (body.children[i] !== tr) body.insertBefore(tr, body.children[i] || null);
      r.cells.forEach((text, k) => {
        const td = tr.children[k];
        if (!td) return;
        if (td.textContent !== text) td.textContent = text;
        td.classList.toggle("gs-warn", !!(r.warn && r.warn[k]));
      });
      const shot = tr.querySelector('td[data-col="shot"]');
      if (shot) shot.title = r.shot || "";
      tr.classList.toggle("gs-crew-selected", !!r.selected);
      tr.classList.toggle("gs-crew-on-air", !!r.on_air);  // its name cell is the tally
      tr.title = r.on_air ? r.drone + " is on air" : "";
      tr.setAttribute("aria-selected", r.selected ? "true" : "false");
    });
    for (const [d, tr] of Object.entries(crewRows)) {
      if (!seen.has(d)) { tr.remove(); delete crewRows[d]; }
    }
  }

  const COLORS = ["#1976d2", "#e53935", "#43a047"];
  function drawPlot(key, tNow) {
    const cv = document.getElementById("gs-plot-" + key);
    if (!cv) return;
    const ctx = cv.getContext("2d");
    const W = cv.width, H = cv.height;
    ctx.clearRect(0, 0, W, H);
    const s = series[key];
    let lo = Infinity, hi = -Infinity;
    for (const row of s) for (const v of row.slice(1)) if (v !== null && v !== undefined) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    if (!isFinite(lo)) return;
    if (hi - lo < 1e-6) { hi += 0.5; lo -= 0.5; }
    const X = (t) => W * (1 - (tNow - t) / PLOT_SPAN);
    const Y = (v) => H - 3 - (H - 6) * (v - lo) / (hi - lo);
    for (let j = 1; j < s[0].length; j++) {
      ctx.strokeStyle = COLORS[(j - 1) % COLORS.length];
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      let pen = false;
      for (const row of s) {
        const v = row[j];
        if (v === null || v === undefined) { pen = false; continue; }
        if (pen) ctx.lineTo(X(row[0]), Y(v)); else ctx.moveTo(X(row[0]), Y(v));
        pen = true;
      }
      ctx.stroke();
    }
    ctx.fillStyle = "#666"; ctx.font = "10px sans-serif";
    ctx.fillText(hi.toPrecision(3), 2, 10); ctx.fillText(lo.toPrecision(3), 2, H - 2);
  }

  gs.apply = function (frame) {
    try {
      const pv = comp("preview");
      for (const [d, pose] of Object.entries(frame.drones)) {
        for (const which of VIEWS) {
          const m = mesh(which, "drone", d);
          if (m) placeDrone(m, pose);
        }
        const sp = mesh("overview", "setpoint", d);
        if (sp) {
          sp.visible = !!pose.setpoint;
          if (pose.setpoint) sp.position.set(pose.setpoint[0], pose.setpoint[1], pose.setpoint[2]);
        }
      }
      // every drone's frustum, where its camera is; hidden while the scene has no camera for it
      for (const d of Object.keys((gs.ids.objects.overview || {}).frustum || {})) {
        const m = mesh("overview", "frustum", d);
        const cam = frame.cameras[d];
        if (!m) continue;
        m.visible = !!cam;
        if (cam) {
          m.position.set(cam.position[0], cam.position[1], cam.position[2]);
          m.rotation.set(cam.euler[0], cam.euler[1], cam.euler[2], "ZXY");
        }
      }
      for (const [a, actor] of Object.entries(frame.actors)) {
        for (const which of VIEWS) {
          const m = mesh(which, "actor", a);
          if (m) {
            m.position.set(actor.position[0], actor.position[1], 0);
            m.rotation.set(0, 0, actor.heading || 0);
          }
        }
      }
      const ov = comp("overview");
      for (const [d, pts] of Object.entries(frame.paths || {})) {
        const id = (gs.ids.objects.overview.path || {})[d];
        if (ov && id) ov.run_method_on_component(id, "set_points", pts.length ? pts : [[0, 0, -100]], null);
      }
      updateCameraViews(frame);
      gs.state.projected = pv && pv.camera && frame.preview ? projectActors(pv, frame.actors) : {};
      drawOverlay(frame);
      updateProgramme(frame);
      updateMonitor(frame);
      updateCrew(frame);
      gs.state.frame = frame;
      gs.state.applied += 1;
      gs.state.applyTimes.push(performance.now());
      if (gs.state.applyTimes.length > 200) gs.state.applyTimes.shift();
    } catch (e) {
      gs.state.errors.push(String(e));
      if (gs.state.errors.length > 20) gs.state.errors.shift();
    }
  };

  // ``r.at``: when the server answered (ms since the epoch); a page rebuilt after a lost
  // connection gets the last reply again with its original stamp.
  gs.reply = function (r) {
    gs.state.lastReply = r;
    gs.state.lastReplyAt = r.at || Date.now();
  };

  // Measured display rate (frames per second) over the last ``n`` frames.
  gs.rate = function (n) {
    const t = gs.state.applyTimes.slice(-(n || 100));
    return t.length < 2 ? 0 : (1000 * (t.length - 1)) / (t[t.length - 1] - t[0]);
  };
})(window.gs);
