"""The learned arbiter: a Diffusion Transformer (adaLN-Zero) that scores the arbiter's options
and produces the chosen primitive's continuous parameters, trained by imitation from
demonstrations (:mod:`arch_bt.demo`). The only package of ARCH-BT's arbitration that imports
torch; the engine core reaches it through the policy registry (``dit``)."""
