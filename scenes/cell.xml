<!-- The static robot cell: a table, a monitor lying flat on it with an emissive textured screen, the lights.
     World frame: table top at z = 0, screen centre above the origin, robot base towards -y.
     The screen texture is a placeholder here; monitorgen.scene resizes it and monitorgen.render overwrites its
     pixels (model.tex_data + mjr_uploadTexture) for every frame, so the model is compiled once per capture. -->
<mujoco model="monitorgen_cell">
  <compiler angle="radian" autolimits="true"/>
  <!-- extent fixes the clipping planes: near = 0.004 * 2.5 = 1 cm, far = 4 * 2.5 = 10 m. -->
  <statistic extent="2.5" center="0 -0.2 0.3"/>
  <visual>
    <global offwidth="640" offheight="640" fovy="42"/>
    <quality shadowsize="2048" offsamples="4"/>
    <map znear="0.004" zfar="4" shadowclip="1.2" shadowscale="0.5"/>
    <!-- A dim headlight: the screen is emissive, and faint lights/shadows on it must stay visible. -->
    <headlight ambient="0.12 0.12 0.12" diffuse="0.12 0.12 0.12" specular="0.15 0.15 0.15"/>
  </visual>

  <asset>
    <!-- 16:9 placeholder, resized by SceneConfig.texture_size. -->
    <texture name="screen" type="2d" colorspace="linear" builtin="flat" width="512" height="288" rgb1="0 0 1" rgb2="0 0 1"/>
    <!-- The renderer sets rgba and emission per pose so that the screen shows its texture exactly where lit at
         the reference level (see monitorgen.render.SceneRenderer.set_screen_emission). -->
    <material name="screen" texture="screen" emission="1" rgba="1 1 1 1" specular="0.08" shininess="0.6"/>
    <material name="bezel" rgba="0.06 0.06 0.07 1" specular="0.3" shininess="0.5"/>
    <texture name="wood" type="2d" builtin="flat" width="64" height="64" rgb1="0.55 0.42 0.3"
             rgb2="0.45 0.33 0.22" mark="random" random="0.15" markrgb="0.5 0.38 0.26"/>
    <material name="table" texture="wood" texrepeat="4 4" rgba="1 1 1 1" specular="0.1"/>
    <material name="floor" rgba="0.3 0.3 0.32 1"/>
    <!-- The screen: two triangles with explicit texture coordinates, so the texture's row 0 is the screen's
         +y edge and its column 0 the -x edge (a 32 inch 16:9 panel, 0.708 m x 0.398 m active area). -->
    <mesh name="screen" inertia="shell" vertex="-0.354 -0.199 0  0.354 -0.199 0  0.354 0.199 0  -0.354 0.199 0"
          texcoord="0 1  1 1  1 0  0 0" face="0 1 2  0 2 3"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.5 -0.6 1.6" dir="-0.3 0.35 -1" directional="false" castshadow="true"
           diffuse="0.55 0.55 0.55" specular="0.4 0.4 0.4" ambient="0.0 0.0 0.0" cutoff="60" exponent="1"/>
    <light name="fill" pos="-0.8 0.6 1.4" dir="0.5 -0.4 -1" castshadow="false"
           diffuse="0.18 0.18 0.2" specular="0.1 0.1 0.1"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.75" material="floor"/>
    <geom name="table" type="box" size="0.8 0.75 0.02" pos="0 -0.25 -0.02" material="table"/>
    <body name="monitor" pos="0 0 0">
      <!-- Panel lying flat, screen up: a 4 cm thick bezel box, the screen 0.5 mm above its top face. -->
      <geom name="bezel" type="box" size="0.372 0.217 0.02" pos="0 0 0.02" material="bezel"/>
      <geom name="screen" type="mesh" mesh="screen" pos="0 0 0.0405" material="screen" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
