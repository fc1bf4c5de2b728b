"""Package data of gsp-drake, installed as ``gsp_drake.data``: the Table 1 geometry, the SDF
generated from it, the shipped initializers and their cross-validation table. Read it through
``gsp_drake.resources``, never by a path relative to the source tree."""
