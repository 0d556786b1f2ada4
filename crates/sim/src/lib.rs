//! Digital twin of the paper rig.
