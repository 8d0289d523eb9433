"""The symbolic side (DESIGN section 4), in the order the data flows:

    model/    URDF -> kinematic tree -> CasADi SX spatial algebra -> dynamics, contact, impacts; robot specs
    control/  expressions on the model: virtual constraints and HZD controller, Bezier, ECBF rows, the leash
    library/  model + control -> the generated functions -> C -> gcc -> generated/lib<name>.so, manifest, wrapper
    gaits/    offline gait design by direct collocation (`python -m codegen.gaits`)

Each imports only those above it in this list (`gaits` skips `library`); nothing imports `runtime`.
"""
