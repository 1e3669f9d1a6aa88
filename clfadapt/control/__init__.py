"""Theorem 1 and Propositions 1-2 for any n: the uncertain system of eq. (3), CLFs and their Lie
derivatives, Sontag's formula, robust terms, the adaptation law, synthesis, the torque bound
(:mod:`.saturation`) and the reference controller. Imports no plant and no engine."""
