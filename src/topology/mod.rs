//! Topology of sets of open curves (main text eq. 1, supplement "Link", "Contact link").
