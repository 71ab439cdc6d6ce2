//! Success predicates and zones: the vocabulary's ([`sayzen_schemas::vocab`]), named here
//! for the sim's users.

pub use sayzen_schemas::vocab::{Predicate, Zone, ZONES, ZONE_EDGE};
