// MathJax's settings for pymdownx.arithmatex (generic mode): it wraps inline math in \( \) and
// display math in \[ \] inside elements of class "arithmatex", the only ones MathJax reads.
window.MathJax = {
  tex: {
    inlineMath: [["\\(", "\\)"]],
    displayMath: [["\\[", "\\]"]],
    processEscapes: true,
    processEnvironments: true,
  },
  options: {
    ignoreHtmlClass: ".*|",
    processHtmlClass: "arithmatex",
  },
};
