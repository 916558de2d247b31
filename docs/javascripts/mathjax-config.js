// MathJax 3, served by the site itself (javascripts/mathjax/, vendored from mathjax@3.2.2).
//
// Two kinds of math reach the browser:
//  - Markdown pages and the API reference: pymdownx.arithmatex (generic) wraps the TeX in
//    <span class="arithmatex">\( ... \)</span> or <div class="arithmatex">\[ ... \]</div>;
//  - lesson pages (notebooks rendered by nbconvert): the raw $...$ and $$...$$ of the markdown cells.
// So both delimiter pairs are on, and MathJax's default ignore/process classes are kept
// (material's documented config ignores everything outside .arithmatex, which leaves the
// notebooks' math raw). Code (<pre>, <code>) is skipped by MathJax's default skipHtmlTags.
window.MathJax = {
  tex: {
    inlineMath: [["\\(", "\\)"], ["$", "$"]],
    displayMath: [["\\[", "\\]"], ["$$", "$$"]],
    processEscapes: true,
    processEnvironments: true,
    tags: "ams",
  },
  options: {
    // MathJax 3's defaults: skip elements of class "mathjax_ignore", force "mathjax_process"
  },
  // The fonts load from [mathjax]/output/chtml/fonts/woff-v2, next to tex-mml-chtml.js.
};

// With material's instant navigation (not enabled here) pages swap without a reload; typeset again then.
if (typeof document$ !== "undefined") {
  document$.subscribe(() => {
    if (window.MathJax && MathJax.typesetPromise) {
      MathJax.startup.output.clearCache();
      MathJax.typesetClear();
      MathJax.texReset();
      MathJax.typesetPromise();
    }
  });
}
