"""Report assembly: figures drawn from results only; one HTML file and a PDF with the same
content."""

from .figures import (
    compression_figure,
    phi_alpha_figure,
    sample_figures,
    spectrum_figure,
)
from .html import render_html
from .pdf import render_pdf

__all__ = [
    "spectrum_figure",
    "compression_figure",
    "phi_alpha_figure",
    "sample_figures",
    "render_html",
    "render_pdf",
]
