"""Classical baselines for ssap: the paper's analytic controller and a local LQR."""
