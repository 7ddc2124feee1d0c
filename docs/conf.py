"""Sphinx configuration of the mares-ea documentation (built by tests/test_docs.py)."""

import mares_ea

project = "mares-ea"
author = "the mares-ea developers"
release = version = mares_ea.__version__

extensions = [
    "sphinx.ext.autodoc",
    "numpydoc",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build"]
html_theme = "alabaster"

# Every cross-reference must resolve, so a renamed or undocumented target fails the build.
nitpicky = True
nitpick_ignore = [
    # The export module's docstrings name the private helper that forms the allocation's
    # pseudo-inverse, for maintainers: it has no public page to link to.
    ("py:func", "_minimum_norm_inverse"),
]
autodoc_default_options = {"members": True, "undoc-members": True, "imported-members": True}
autodoc_member_order = "bysource"
# The numpydoc "Parameters" sections carry the types; the signatures' own annotations would
# name private modules (mares_ea.eigenstructure...) that the reference documents under the
# public names, so they are not repeated.
autodoc_typehints = "none"
numpydoc_show_class_members = False
myst_heading_anchors = 3


def _resolve_by_unique_suffix(app, env, node, contnode):
    """Resolve a short Python reference (``Vehicle.linearize`` written in another module's
    docstring) to the one documented object whose name ends with it; an ambiguous or unknown
    name stays unresolved and fails the build."""
    if node.get("refdomain") != "py":
        return None
    domain = env.get_domain("py")
    target = node["reftarget"]
    matches = [name for name in domain.objects if name.endswith("." + target)]
    if len(matches) != 1:
        return None
    return domain.resolve_xref(
        env, node["refdoc"], app.builder, node["reftype"], matches[0], node, contnode
    )


def setup(app):
    app.connect("missing-reference", _resolve_by_unique_suffix)

