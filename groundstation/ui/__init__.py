"""The five-panel web interface of the ground station (paper, section 6): preview, scene,
monitor, controls and the PSL interpreter, served by NiceGUI inside the runtime's loop.

>>> from groundstation.ui import serve_ui, add_ui_arguments   # doctest: +SKIP
"""

from groundstation.ui.app import add_ui_arguments, serve_ui, ui_options, ui_url
from groundstation.ui.view import UiError

__all__ = ["serve_ui", "add_ui_arguments", "ui_options", "ui_url", "UiError"]
