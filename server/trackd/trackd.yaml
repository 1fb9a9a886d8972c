# /etc/cvbar/trackd.yaml: the config cvbar-trackd.service reads (installed
# from server/trackd/trackd.yaml; server/trackd/deploy.md). Every key left
# out keeps the embedded default, which `cvbar-trackd --print-config` prints
# with every key (README.md's config table explains each one). Check an edit
# before restarting the service:
#   cvbar-trackd --check-config --config /etc/cvbar/trackd.yaml
#
# As shipped it runs the built-in synthetic rig on loopback, so the service
# starts on a machine without cameras. On the capture PC, switch the source
# to the cameras and give the rig calibration (cvbar-calib rig --out ...).
name: cvbar-trackd
network:
  bind: 127.0.0.1
  port: 7700
  # To serve the display machines, bind the LAN address; then a token file is
  # required (one token a line; owned by cvbar-trackd, mode 0600):
  # bind: 0.0.0.0
  # token_file: /etc/cvbar/tokens
source:
  kind: synthetic
  realtime: true
  # kind: v4l2
  # fps: 60
  # cameras:
  #   - {device: /dev/video0}
  #   - {device: /dev/video2, controls: {exposure_auto: 1, exposure_absolute: 156, gain: 10}}
  # v4l2: {width: 640, height: 480, pixel_format: YUYV}
# calibration: /etc/cvbar/rig.yaml
stats_interval_s: 60  # one health line a minute in the journal
