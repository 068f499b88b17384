(function () {
  'use strict';
  var sel = { task: document.getElementById('f-task'), aspect: document.getElementById('f-aspect'),
              status: document.getElementById('f-status') };
  var cards = Array.prototype.slice.call(document.querySelectorAll('article.seg'));
  function stateMatches(state, want) {
    if (!want) return true;
    if (want === 'problem') return state === 'failed' || state === 'contradicted';
    return state === want;
  }
  function choose(select, value) {
    var found = false;
    for (var i = 0; i < select.options.length; i++) found = found || select.options[i].value === value;
    if (!found) {
      var o = document.createElement('option');
      o.value = value;
      o.textContent = value + ' (from the link)';
      select.appendChild(o);
    }
    select.value = value;
  }
  function apply() {
    var f = { task: sel.task.value, aspect: sel.aspect.value, status: sel.status.value };
    var shown = 0;
    cards.forEach(function (card) {
      var visible = !f.task || card.getAttribute('data-task') === f.task;
      var stateHit = false;
      card.querySelectorAll('section.asp').forEach(function (row) {
        var rowVisible = !f.aspect || row.getAttribute('data-aspect') === f.aspect;
        row.hidden = !rowVisible;
        row.setAttribute('data-visible', rowVisible ? '1' : '0');
        if (rowVisible && stateMatches(row.getAttribute('data-state'), f.status)) stateHit = true;
      });
      visible = visible && stateHit;
      card.hidden = !visible;
      card.setAttribute('data-visible', visible ? '1' : '0');
      if (visible) shown++;
    });
    var text = shown + ' of ' + cards.length + ' segments shown';
    document.getElementById('shown').textContent = text;
    document.body.setAttribute('data-shown', String(shown));
    document.body.setAttribute('data-filter', new URLSearchParams(current()).toString());
  }
  function current() {
    var p = {};
    ['task', 'aspect', 'status'].forEach(function (k) { if (sel[k].value) p[k] = sel[k].value; });
    return p;
  }
  function fromHash() {
    var p = new URLSearchParams(location.hash.replace(/^#/, ''));
    ['task', 'aspect', 'status'].forEach(function (k) { choose(sel[k], p.get(k) || ''); });
    apply();
  }
  function toHash() {
    var q = new URLSearchParams(current()).toString();
    if (q !== location.hash.replace(/^#/, '')) history.replaceState(null, '', q ? '#' + q : location.pathname);
    apply();
  }
  ['task', 'aspect', 'status'].forEach(function (k) { sel[k].addEventListener('change', toHash); });
  document.getElementById('only-problems').addEventListener('click', function () {
    sel.aspect.value = '';
    sel.status.value = 'problem';
    toHash();
  });
  document.getElementById('reset').addEventListener('click', function () {
    sel.task.value = ''; sel.aspect.value = ''; sel.status.value = '';
    toHash();
  });
  window.addEventListener('hashchange', fromHash);
  fromHash();
})();
