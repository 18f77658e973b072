"""The GUI panels of the sidebar, one module each, on the tabs of `tabs`.

`core` holds the panel base, the Joints / Constraints panels and the set of panels an app shows.
"""
