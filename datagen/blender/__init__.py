"""Everything that imports bpy: materials, scene building, Cycles rendering, ID-pass masks."""
