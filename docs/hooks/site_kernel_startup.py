"""IPython start-up code for the kernels that execute the lessons for the site (not for students).

The docs hook copies this file into a temporary IPython profile's ``startup/`` folder, so
only the site build's kernels run it. It does two things:

- every matplotlib figure is also offered as HTML, an ``<img>`` whose ``alt`` text is the
  figure's title (its suptitle, else its axes' titles, else its axis labels); nbconvert
  prefers HTML to PNG, so the page gets a described image instead of nbconvert's
  "No description has been provided for this image";
- matplotlib's log messages and warnings stay out of the page (they would render as pink
  stderr boxes); the tests, which execute the lessons without this file, still see them.
"""
import base64
import html
import io
import logging
import warnings

logging.getLogger("matplotlib").setLevel(logging.ERROR)
warnings.filterwarnings("ignore", module="matplotlib")


def _figure_alt(fig) -> str:
    titles = []
    if getattr(fig, "_suptitle", None) is not None and fig._suptitle.get_text():
        titles.append(fig._suptitle.get_text())
    titles += [ax.get_title() for ax in fig.axes if ax.get_title()]
    if not titles:
        titles = [f"{ax.get_ylabel()} against {ax.get_xlabel()}" for ax in fig.axes if ax.get_xlabel() and ax.get_ylabel()]
    text = "; ".join(dict.fromkeys(t.strip() for t in titles if t.strip()))
    return "Figure: " + text if text else "Figure"


def _figure_html(fig):
    if not fig.axes:
        return None
    buffer = io.BytesIO()
    fig.canvas.print_figure(buffer, format="png", bbox_inches="tight")
    data = base64.b64encode(buffer.getvalue()).decode("ascii")
    return f'<img alt="{html.escape(_figure_alt(fig), quote=True)}" src="data:image/png;base64,{data}">'


def _register(*_):
    from matplotlib.figure import Figure

    get_ipython().display_formatter.formatters["text/html"].for_type(Figure, _figure_html)  # noqa: F821


# The inline backend clears every formatter of Figure when it switches on (at the first pyplot
# import): switch it on here, then register, and again before each cell in case it switches again.
import matplotlib.pyplot as _plt  # noqa: E402

_plt.close(_plt.figure())  # the backend is chosen at the first figure, not at the import
_register()
get_ipython().events.register("pre_run_cell", _register)  # noqa: F821
