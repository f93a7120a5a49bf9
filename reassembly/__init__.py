"""The paper's algorithms (numpy/scipy/OpenCV/SQLite only; no torch at import)."""
