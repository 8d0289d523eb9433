"""Controller and barrier expressions on the symbolic model: virtual constraints and the HZD
baseline controller, Bezier polynomials, ECBF rows of the safety QP, the actuated leash."""
