"""Online step planning at every touchdown: the MPC of eq. (15)-(16), the landing shift of
eq. (17), and the planners built on them, all behind one interface."""
