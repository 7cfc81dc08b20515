<ParameterList name="FracH2">
  <ParameterList name="Discretization">
    <Parameter name="Nx" type="double" value="41"/>
  </ParameterList>
</ParameterList>
