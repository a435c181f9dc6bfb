# Several controllers on identical episodes:  controller=all  (or controller=all 'controller.names=[cnn,pnp]')
name: all
names: [cnn, oracle, pnp, photometric, flow_ibvs]
