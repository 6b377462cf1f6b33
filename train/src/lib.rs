//! Training of SLR: the three stages and the motion translator, checkpoints, resume and
//! validation. Nothing here yet: see the `train` issue.
