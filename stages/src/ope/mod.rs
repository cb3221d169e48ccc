//! Off-policy estimators and the BCa bootstrap. Not implemented yet.
