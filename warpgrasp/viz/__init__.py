"""Looking at grasps: a self-contained HTML viewer (WebGL, canvas 2D fallback), a live local server for it, and
headless PNG grids from a small numpy rasteriser. Commands: `warpgrasp show`, `warpgrasp render`."""

from .common import VizInputError, select_grasps
from .html import build_page, write_html
from .live import LiveServer, serve
from .render import rasterize, render_grasp, render_grid

__all__ = ["write_html", "build_page", "serve", "LiveServer", "render_grid", "render_grasp", "rasterize",
           "select_grasps", "VizInputError"]
