# Figure 6's two evolved controllers, modular (§3.4) and non-modular (§3.3), trained as one
# job: both populations are evaluated in one batch, each evolves on its own. The run folder
# holds one ordinary run folder per controller: RUN_DIR/modular and RUN_DIR/nonmodular.
kind: pair
