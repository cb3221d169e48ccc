//! Weighted doubly robust. Not implemented yet.

use super::weights::PolicyPass;
use super::{OpeConfig, Terms};
use crate::data::{Dataset, Policy};
use crate::{Error, Result};

/// Not implemented yet.
pub(crate) fn terms(
    _data: &Dataset,
    _policy: &Policy,
    _pass: PolicyPass,
    _cfg: &OpeConfig,
) -> Result<Terms> {
    Err(Error::Data("wdr is not implemented yet".into()))
}
