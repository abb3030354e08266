// Live updates for the dashboard's tables: one EventSource on /api/v1/events (job and campaign
// changes as JSON snapshots). Rows are updated in place and new ones inserted with DOM calls
// (textContent only, never innerHTML), so nothing from the server is parsed as markup here.
(function () {
  'use strict';
  var TERMINAL = { succeeded: 1, failed: 1, cancelled: 1 };
  var live, since, source, lastSeen = 0;

  function setText(root, sel, text) {
    var el = root.querySelector(sel);
    if (el && el.textContent !== text) { el.textContent = text; }
    return el;
  }
  function setStatus(root, status) {
    var el = setText(root, '.status', status);
    if (el) { el.className = 'status s-' + status; }
  }
  function pct(p) { return Math.round(p * 100) + ' %'; }
  function shortId(id) { return id.length > 8 ? id.slice(0, 8) : id; }
  function utc(ms) { return new Date(ms).toISOString().slice(0, 19).replace('T', ' '); }
  function cell(tr, text, cls) {
    var td = document.createElement('td');
    if (cls) { td.className = cls; }
    if (text !== null && text !== undefined) { td.textContent = text; }
    tr.appendChild(td);
    return td;
  }
  function link(td, href, text, cls) {
    var a = document.createElement('a');
    a.href = href;
    a.textContent = text;
    if (cls) { a.className = cls; }
    td.appendChild(a);
  }
  function progressCell(tr, value, max, label, labelClass) {
    var td = cell(tr, null, 'prog');
    var p = document.createElement('progress');
    p.max = max;
    p.value = value;
    td.appendChild(p);
    td.appendChild(document.createTextNode(' '));
    var s = document.createElement('span');
    s.className = labelClass;
    s.textContent = label;
    td.appendChild(s);
  }
  function cancelForm(td, table, action) {
    if (table.dataset.canCancel !== 'yes') { return; }
    var f = document.createElement('form');
    f.method = 'post';
    f.action = action;
    f.className = 'inline cancel';
    [['csrf', table.dataset.csrf], ['next', table.dataset.here]].forEach(function (kv) {
      var i = document.createElement('input');
      i.type = 'hidden';
      i.name = kv[0];
      i.value = kv[1] || '';
      f.appendChild(i);
    });
    var b = document.createElement('button');
    b.type = 'submit';
    b.textContent = 'Cancel';
    f.appendChild(b);
    td.appendChild(f);
  }
  function noteChanged() {
    var n = document.getElementById('reload-note');
    if (n) { n.hidden = false; }
  }

  function onJob(j) {
    var rows = document.querySelectorAll('[data-job-id="' + CSS.escape(j.id) + '"]');
    rows.forEach(function (el) {
      setStatus(el, j.status);
      var p = el.querySelector('progress');
      if (p) { p.value = j.progress; }
      setText(el, '.pct', pct(j.progress));
      setText(el, '.error', j.error || '');
      if (TERMINAL[j.status]) {
        el.querySelectorAll('form.cancel').forEach(function (f) { f.remove(); });
      }
      if (el.dataset.pageStatus && el.dataset.pageStatus !== j.status && TERMINAL[j.status]) {
        noteChanged();
      }
    });
    var table = document.getElementById('jobs');
    if (rows.length || !table || table.dataset.liveInsert !== 'yes') { return; }
    if (table.dataset.filterStatus && table.dataset.filterStatus !== j.status) { return; }
    if (table.dataset.filterKind && table.dataset.filterKind !== j.kind) { return; }
    if (table.dataset.filterCampaign && table.dataset.filterCampaign !== j.campaign_id) { return; }
    var tr = document.createElement('tr');
    tr.dataset.jobId = j.id;
    link(cell(tr, null), '/jobs/' + encodeURIComponent(j.id), shortId(j.id), 'mono');
    cell(tr, j.kind);
    cell(tr, j.status, 'status s-' + j.status);
    progressCell(tr, j.progress, 1, pct(j.progress), 'pct');
    var camp = cell(tr, null);
    if (j.campaign_id) { link(camp, '/campaigns/' + encodeURIComponent(j.campaign_id), shortId(j.campaign_id), 'mono'); }
    cell(tr, utc(j.created_at), 'date');
    cell(tr, j.error || '', 'error');
    var act = cell(tr, null, 'actions');
    if (!TERMINAL[j.status]) { cancelForm(act, table, '/jobs/' + encodeURIComponent(j.id) + '/cancel'); }
    table.tBodies[0].insertBefore(tr, table.tBodies[0].firstChild);
  }

  // The campaign page's sequential stage: on every change of its campaign, re-read the table
  // rows (JSON, written with textContent) and reload each target's plot image.
  var seqRuns = null;
  function refreshSequential(c) {
    var table = document.querySelector('table.sequential[data-sequential-live]');
    var page = document.querySelector('table.fields[data-campaign-id]');
    if (!table || !page || page.dataset.campaignId !== c.id) { return; }
    var key = c.runs_succeeded + '/' + c.runs_total + '/' + c.stage + '/' + c.status;
    if (key === seqRuns) { return; }
    seqRuns = key;
    fetch(table.dataset.sequentialLive, { credentials: 'same-origin', cache: 'no-store' })
      .then(function (r) { return r.ok ? r.json() : null; })
      .then(function (d) {
        if (!d || !d.rows) { return; }
        d.rows.forEach(function (row, k) {
          var tr = table.querySelector('tr[data-sequential="' + k + '"]');
          if (!tr) { noteChanged(); return; }
          row.actual.forEach(function (x, i) { setText(tr, '.seq-x' + i, x); });
          setText(tr, '.seq-mean', row.mean);
          setText(tr, '.seq-ci', row.ci);
          setText(tr, '.seq-n', row.n);
          setText(tr, '.seq-ended', row.ended_by);
          setText(tr, '.seq-runs', row.runs);
          setText(tr, '.seq-rounds', String(row.rounds));
        });
        document.querySelectorAll('img.live-plot').forEach(function (img) {
          img.src = img.src.replace(/\?.*$/, '') + '?r=' + encodeURIComponent(key);
        });
      })
      .catch(function () {});
  }

  function onCampaign(c) {
    refreshSequential(c);
    var rows = document.querySelectorAll('[data-campaign-id="' + CSS.escape(c.id) + '"]');
    rows.forEach(function (el) {
      setStatus(el, c.status);
      setText(el, '.stage', c.stage);
      // Succeeded runs against the plan's runs, not against the runs created so far.
      var planned = el.querySelector('[data-runs-planned]');
      var total = Math.max(c.runs_total, planned ? Number(planned.dataset.runsPlanned) || 0 : 0);
      var p = el.querySelector('progress');
      if (p) { p.max = Math.max(total, 1); p.value = c.runs_succeeded; }
      setText(el, '.runs', c.runs_succeeded + '/' + total);
      setText(el, '.error', c.error || '');
      if (c.status !== 'running') {
        el.querySelectorAll('form.cancel').forEach(function (f) { f.remove(); });
      }
      if (el.dataset.pageStage && (el.dataset.pageStage !== c.stage || el.dataset.pageStatus !== c.status)) {
        noteChanged();
      }
    });
    var table = document.getElementById('campaigns');
    if (rows.length || !table || table.dataset.liveInsert !== 'yes') { return; }
    var tr = document.createElement('tr');
    tr.dataset.campaignId = c.id;
    link(cell(tr, null), '/campaigns/' + encodeURIComponent(c.id), c.name);
    cell(tr, c.kind);
    cell(tr, c.status, 'status s-' + c.status);
    cell(tr, c.stage, 'stage');
    progressCell(tr, c.runs_succeeded, Math.max(c.runs_total, 1), c.runs_succeeded + '/' + c.runs_total, 'runs');
    cell(tr, utc(c.created_at), 'date');
    cell(tr, c.error || '', 'error');
    var act = cell(tr, null, 'actions');
    if (c.status === 'running') { cancelForm(act, table, '/campaigns/' + encodeURIComponent(c.id) + '/cancel'); }
    table.tBodies[0].insertBefore(tr, table.tBodies[0].firstChild);
  }

  function handle(fn) {
    return function (e) {
      var data;
      try { data = JSON.parse(e.data); } catch (err) { return; }
      if (data.updated_at > lastSeen) { lastSeen = data.updated_at; }
      fn(data);
    };
  }

  function connect() {
    var from = lastSeen ? lastSeen - 5000 : since;
    source = new EventSource('/api/v1/events' + (from ? '?since=' + encodeURIComponent(from) : ''));
    source.onopen = function () { live.textContent = 'live'; live.className = 'live on'; };
    source.onerror = function () {
      live.textContent = 'live: reconnecting…';
      live.className = 'live';
      source.close();
      setTimeout(connect, 2000);
    };
    source.addEventListener('job', handle(onJob));
    source.addEventListener('campaign', handle(onCampaign));
    source.addEventListener('lagged', function () { window.location.reload(); });
  }

  document.addEventListener('DOMContentLoaded', function () {
    live = document.getElementById('live');
    since = Number(document.body.dataset.since) || 0;
    if (!live || !window.EventSource) { return; }
    connect();
  });
}());
