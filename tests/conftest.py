"""Test-suite root. The helper modules (truth.py, polling.py and the per-directory ones) are put on
sys.path by the `pythonpath` setting in pyproject.toml, so any test can `import truth`."""
