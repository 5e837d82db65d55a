"""Importers of depth data recorded elsewhere into the project's recording format
(``robotapp import``, docs/importing.md): ROS 1 and ROS 2 bags (:mod:`.rosbag`, with
rosbags) and folders of 16-bit PNG or PGM depth images (:mod:`.image_folder`), with the
camera presets (:mod:`.camera_presets`), tf and the mount from it (:mod:`.tf_tree`), the
mount from the floor (:mod:`.mount_estimate`), what they share (:mod:`.common`) and the
command's work (:mod:`.run`)."""
