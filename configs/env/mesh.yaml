# Any STL/OBJ/PLY mesh as an environment: env=mesh env.mesh.path=building.obj [env.mesh.up_axis=auto|x|y|z|-y...]
# [env.mesh.scale=0.001] [env.mesh.bbox=[x0,y0,z0,x1,y1,z1]] [env.mesh.start=[x,y,z,yaw]]
defaults:
  - env_schema
family: mesh
scene_seed: 0
mesh:
  path: ${oc.env:CAVEAT_MESH,assets/meshes/l_building.obj}
  up_axis: auto  # the thinnest extent of the mesh is up (l_building.obj: y; office.obj: z)
