"""Synthetic TransFrag27K-style data: parametric objects, Voronoi fracture, Cycles renders, annotations."""
