"""Dataset writers and readers: per-image files, COCO, authors' layout, manifest, verify, preview."""
