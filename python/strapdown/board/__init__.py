"""The simulated board: the real firmware built for the Uno and run in simavr
(sim/hil, virtual SEN-10724 chips), and its stream compared with the host. The
`strapdown hil` command and the tests both use these."""
