# Several controllers on identical episodes:  controller=all  (or controller=all 'controller.names=[cnn,pnp]')
# Each controller's own config is composed below its name, so `controller.cnn.ckpt=...` or
# `controller.pnp.detector=orb` override one of them. A new controller: its conf/controller/NAME.yaml
# and one line `- NAME@NAME` below (docs/extending.md); names: null runs every controller listed here.
defaults:
  - cnn@cnn
  - oracle@oracle
  - pnp@pnp
  - photometric@photometric
  - flow_ibvs@flow_ibvs
  - _self_

name: all
names: null
