/* toknet-bench report: render the page's plotly figures and make tables sortable. */
(function () {
  "use strict";

  function renderPlots() {
    var node = document.getElementById("figures");
    var figs = node ? JSON.parse(node.textContent || "{}") : {};
    var ids = Object.keys(figs);
    var config = { displaylogo: false, responsive: true,
                   modeBarButtonsToRemove: ["select2d", "lasso2d"] };
    var pending = [];
    ids.forEach(function (id) {
      var el = document.getElementById(id);
      if (!el) { console.warn("report: no element for figure " + id); return; }
      pending.push(Plotly.newPlot(el, figs[id].data, figs[id].layout, config));
    });
    Promise.all(pending).then(function () {
      document.body.setAttribute("data-plots-rendered", String(pending.length));
      document.body.setAttribute("data-plots-ms", String(Math.round(performance.now())));
    });
  }

  function cellValue(row, index, numeric) {
    var cell = row.cells[index];
    if (!cell) { return numeric ? NaN : ""; }
    var key = cell.getAttribute("data-sort");
    if (numeric) {
      var v = parseFloat(key !== null ? key : cell.textContent);
      return isNaN(v) ? NaN : v;
    }
    return (key !== null ? key : cell.textContent).trim().toLowerCase();
  }

  function sortTable(table, index, th) {
    var body = table.tBodies[0];
    if (!body) { return; }
    var numeric = th.getAttribute("data-type") !== "text";
    var asc = th.getAttribute("aria-sort") !== "ascending";
    Array.prototype.forEach.call(th.parentNode.children, function (h) { h.removeAttribute("aria-sort"); });
    th.setAttribute("aria-sort", asc ? "ascending" : "descending");
    var rows = Array.prototype.slice.call(body.rows);
    rows.forEach(function (r, i) { r._pos = i; });
    rows.sort(function (a, b) {
      var x = cellValue(a, index, numeric), y = cellValue(b, index, numeric), c;
      if (numeric) {
        var nx = isNaN(x), ny = isNaN(y);
        if (nx || ny) { c = nx === ny ? 0 : (nx ? 1 : -1); return c || a._pos - b._pos; }  /* missing last */
        c = x - y;
      } else {
        c = x < y ? -1 : (x > y ? 1 : 0);
      }
      return (asc ? c : -c) || a._pos - b._pos;
    });
    rows.forEach(function (r) { body.appendChild(r); });
  }

  function makeSortable() {
    Array.prototype.forEach.call(document.querySelectorAll("table.sortable"), function (table) {
      var head = table.tHead && table.tHead.rows[0];
      if (!head) { return; }
      Array.prototype.forEach.call(head.cells, function (th, index) {
        th.setAttribute("tabindex", "0");
        th.addEventListener("click", function () { sortTable(table, index, th); });
        th.addEventListener("keydown", function (e) {
          if (e.key === "Enter" || e.key === " ") { e.preventDefault(); sortTable(table, index, th); }
        });
      });
    });
  }

  function start() {
    makeSortable();
    if (typeof Plotly === "undefined") {
      console.error("report: plotly.min.js did not load");
      return;
    }
    renderPlots();
  }

  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", start);
  } else {
    start();
  }
})();
