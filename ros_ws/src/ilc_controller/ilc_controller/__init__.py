"""PD feedback loop and PD-type iterative learning controller (ILC) learner."""
