// Display equations that are wider than the column are scaled down to fit it, instead of
// scrolling sideways (MathJax 3 does not break lines). Runs once MathJax has typeset the
// page, and again when the window is resized.
(function () {
  function fit() {
    document.querySelectorAll('mjx-container[display="true"]').forEach(function (box) {
      box.style.fontSize = "";
      var column = box.parentElement ? box.parentElement.clientWidth : box.clientWidth;
      var width = box.firstElementChild ? box.firstElementChild.getBoundingClientRect().width : box.scrollWidth;
      if (column > 0 && width > column) {
        box.style.fontSize = Math.max(50, Math.floor((100 * column) / width)) + "%";
      }
    });
  }
  function whenTypeset() {
    if (window.MathJax && MathJax.startup && MathJax.startup.promise) {
      MathJax.startup.promise.then(fit);
    } else {
      setTimeout(whenTypeset, 100);
    }
  }
  window.addEventListener("resize", fit);
  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", whenTypeset);
  } else {
    whenTypeset();
  }
})();
