<!-- Case 2's steady problem on the irregular particle set of the paper's Fig. 2: the
     points of a uniform grid inside the disk |x| <= 4. -->
<ParameterList name="FracH2">
  <Parameter name="Problem" type="string" value="Case 2 steady"/>
  <ParameterList name="Discretization">
    <Parameter name="Alpha" type="double" value="1.5"/>
    <Parameter name="Nx" type="int" value="61"/>
    <Parameter name="Particles" type="string" value="Disk"/>
  </ParameterList>
  <ParameterList name="Output">
    <Parameter name="Summary file" type="string" value="disk-summary.json"/>
    <Parameter name="Profile file" type="string" value="disk-profile.csv"/>
    <Parameter name="VTK file" type="string" value="disk-field.vtk"/>
    <Parameter name="PNG file" type="string" value="disk-field.png"/>
  </ParameterList>
</ParameterList>
